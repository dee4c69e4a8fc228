//! The plant: platform rigid body, six hydraulic legs and their moving masses,
//! integrated jointly with classical RK4 at a fixed step, sub-stepped by a
//! stiffness guard where a chamber's orifice pole would make RK4 unstable.
//!
//! State: platform origin position `d` and velocity `v` in {B}, orientation as a
//! unit quaternion (`base_from_platform`), angular velocity `omega` in {B}, and
//! the four hydraulic states of each leg. Working with the twist `[v; omega]`
//! and a quaternion (Newton-Euler) rather than Euler angles keeps the plant free
//! of trigonometry and of the Euler singularity, and makes it an independent
//! check of `stewart-kin`'s `D, C, G` (the tests compare them).
//!
//! Equations of motion, about the platform origin, in {B}:
//!
//! ```text
//! (M_p + M_legs) [v_dot; w_dot] = sum_i f_i [n_i; a_i x n_i] + W_gravity
//!                                 - [m w x (w x c); w x I_O w] - sum_i [h_i; a_i x h_i]
//! ```
//!
//! with `M_p = [[m I, -m [c]x], [m [c]x, I_O]]` (`c`, `I_O` rotated into {B}),
//! `a_i = R p_i`, `f_i` the net actuator force of leg `i`, and the leg terms from
//! the moving parts: each leg's rod (sliding with the platform joint) and barrel
//! (swinging about the base joint) are slender bodies on the leg axis, whose
//! kinetic energy `1/2 (mu_a l_dot^2 + mu_p |P u|^2)` (`u` the platform joint's
//! velocity, `P = I - n n^T`) gives the mass matrix term
//! `J_a^T (mu_a n n^T + mu_p P) J_a` and, by d'Alembert, the velocity-product
//! and gravity term `h_i`. This is the exact Lagrangian of those bodies (spin
//! about the leg axis neglected), so the total energy is conserved when the
//! hydraulics are lossless.

use hydraulic_model::{
    ActuatorParams, LegModel, LegOutputs, LegState, LegStateDerivative, Supply,
    effective_bulk_modulus_pa, end_stop_energy_j, oil_energy_j, orifice_sqrt_slope,
    rest_pressures_pa, rest_spool,
};
use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};
use stewart_kin::{Geometry, InertialParams, Matrix6, Pose, Vector6};

use crate::LEGS;
use crate::config::{IntegratorScheme, LegMasses, PlantConfig};
use crate::exp_rk4::ExpWeights;

/// Why the plant refused something.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// The requested pose is not reachable (leg out of stroke, singular, NaN).
    #[error("pose not reachable: {0}")]
    Kinematics(#[from] stewart_kin::KinError),
    /// The leg Jacobian is singular at the requested pose.
    #[error("the leg Jacobian is singular at the requested pose")]
    Singular,
    /// Static equilibrium at the pose needs more force on a leg than the supply can give.
    #[error("leg {} cannot hold {force_n:.0} N at rest with the available supply", leg + 1)]
    CannotHold {
        /// The leg, 0-based.
        leg: usize,
        /// The force it would need, N.
        force_n: f64,
    },
    /// A valve command was not finite (the held command is unchanged).
    #[error("valve command for leg {} is not finite", leg + 1)]
    NonFiniteCommand {
        /// The leg, 0-based.
        leg: usize,
    },
    /// An integration step produced a non-finite state; the step was undone.
    #[error(
        "the simulated plant diverged at t = {time_s:.6} s: the {state}{} left its bounds (became non-finite); the step was undone",
        leg.map(|l| format!(" of leg {}", l + 1)).unwrap_or_default()
    )]
    Diverged {
        /// Simulated time at the start of the step that failed, s.
        time_s: f64,
        /// The first state found non-finite (`PlantState::first_non_finite`).
        state: &'static str,
        /// Its leg (0-based) for a leg state.
        leg: Option<usize>,
    },
    /// A parameter given in code is not usable.
    #[error("invalid plant parameter `{key}`: {reason}")]
    Invalid {
        /// The parameter.
        key: &'static str,
        /// Why.
        reason: String,
    },
}

/// The integrated state of the plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    /// Position `d` of the platform origin in {B}, m.
    pub position_m: Vector3<f64>,
    /// Orientation `base_from_platform` as a quaternion (kept unit-norm by the
    /// integrator).
    pub orientation: Quaternion<f64>,
    /// Velocity of the platform origin in {B}, m/s.
    pub velocity_mps: Vector3<f64>,
    /// Angular velocity of the platform in {B}, rad/s.
    pub angular_velocity_rad_s: Vector3<f64>,
    /// Hydraulic state of each leg.
    pub legs: [LegState; LEGS],
}

/// The components of a state or of its derivative in
/// [`PlantState::components`]' order.
fn components(rigid: [&[f64]; 4], legs: &[[f64; 4]; LEGS]) -> [f64; PlantState::COMPONENTS] {
    let mut v = [0.0; PlantState::COMPONENTS];
    let mut k = 0;
    for part in rigid.into_iter().chain(legs.iter().map(|l| &l[..])) {
        v[k..k + part.len()].copy_from_slice(part);
        k += part.len();
    }
    v
}

impl PlantState {
    /// How many numbers a state (or its [`StateDerivative`]) is: position 3,
    /// orientation 4, velocity 3, angular velocity 3, and 4 per leg.
    pub const COMPONENTS: usize = 13 + 4 * LEGS;

    /// The state as numbers: position, orientation (the quaternion's
    /// coordinates `i, j, k, w`), velocity, angular velocity, then each
    /// leg's spool position, spool velocity, `P1` and `P2`.
    pub fn components(&self) -> [f64; Self::COMPONENTS] {
        components(
            [
                self.position_m.as_slice(),
                self.orientation.coords.as_slice(),
                self.velocity_mps.as_slice(),
                self.angular_velocity_rad_s.as_slice(),
            ],
            &self
                .legs
                .map(|l| [l.spool_pos, l.spool_vel, l.p1_pa, l.p2_pa]),
        )
    }

    /// All components finite.
    pub fn is_finite(&self) -> bool {
        self.position_m.iter().all(|v| v.is_finite())
            && self.orientation.coords.iter().all(|v| v.is_finite())
            && self.velocity_mps.iter().all(|v| v.is_finite())
            && self.angular_velocity_rad_s.iter().all(|v| v.is_finite())
            && self.legs.iter().all(LegState::is_finite)
    }

    /// The first non-finite state, named, with its leg (0-based) for a leg
    /// state; `None` if all are finite.
    pub fn first_non_finite(&self) -> Option<(&'static str, Option<usize>)> {
        let all = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let body = [
            ("platform position", all(self.position_m.as_slice())),
            (
                "platform orientation",
                all(self.orientation.coords.as_slice()),
            ),
            ("platform velocity", all(self.velocity_mps.as_slice())),
            (
                "platform angular velocity",
                all(self.angular_velocity_rad_s.as_slice()),
            ),
        ];
        if let Some((name, _)) = body.iter().find(|(_, ok)| !ok) {
            return Some((name, None));
        }
        self.legs.iter().enumerate().find_map(|(i, l)| {
            let states = [
                ("spool position", l.spool_pos),
                ("spool velocity", l.spool_vel),
                ("cap-side pressure p1", l.p1_pa),
                ("rod-side pressure p2", l.p2_pa),
            ];
            let bad = states.iter().find(|(_, v)| !v.is_finite())?;
            Some((bad.0, Some(i)))
        })
    }

    /// The sum of all components: finite if (and, short of overflow, only
    /// if) every component is.
    #[inline]
    fn sum(&self) -> f64 {
        let body = self.position_m.sum()
            + self.orientation.coords.sum()
            + self.velocity_mps.sum()
            + self.angular_velocity_rad_s.sum();
        self.legs.iter().fold(body, |acc, l| {
            acc + l.spool_pos + l.spool_vel + l.p1_pa + l.p2_pa
        })
    }

    fn add_scaled(&self, d: &StateDerivative, h: f64) -> PlantState {
        let mut legs = self.legs;
        for (l, dl) in legs.iter_mut().zip(d.legs.iter()) {
            *l = l.add_scaled(dl, h);
        }
        PlantState {
            position_m: self.position_m + d.position * h,
            orientation: self.orientation + d.orientation * h,
            velocity_mps: self.velocity_mps + d.velocity * h,
            angular_velocity_rad_s: self.angular_velocity_rad_s + d.angular_velocity * h,
            legs,
        }
    }
}

/// Time derivative of [`PlantState`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateDerivative {
    /// `d_dot = v`, m/s.
    pub position: Vector3<f64>,
    /// Quaternion rate `1/2 (0, omega) q`.
    pub orientation: Quaternion<f64>,
    /// `v_dot`, m/s^2.
    pub velocity: Vector3<f64>,
    /// `omega_dot`, rad/s^2.
    pub angular_velocity: Vector3<f64>,
    /// Legs' hydraulic state rates.
    pub legs: [LegStateDerivative; LEGS],
}

impl StateDerivative {
    /// The derivative as numbers, in [`PlantState::components`]' order.
    pub fn components(&self) -> [f64; PlantState::COMPONENTS] {
        components(
            [
                self.position.as_slice(),
                self.orientation.coords.as_slice(),
                self.velocity.as_slice(),
                self.angular_velocity.as_slice(),
            ],
            &self
                .legs
                .map(|l| [l.spool_pos, l.spool_vel, l.p1_pa, l.p2_pa]),
        )
    }

    fn weighted(k1: &Self, k2: &Self, k3: &Self, k4: &Self) -> Self {
        let mut legs = k1.legs;
        for i in 0..LEGS {
            legs[i] = k1.legs[i]
                .add(&k2.legs[i].scale(2.0))
                .add(&k3.legs[i].scale(2.0))
                .add(&k4.legs[i]);
        }
        StateDerivative {
            position: k1.position + (k2.position + k3.position) * 2.0 + k4.position,
            orientation: k1.orientation + (k2.orientation + k3.orientation) * 2.0 + k4.orientation,
            velocity: k1.velocity + (k2.velocity + k3.velocity) * 2.0 + k4.velocity,
            angular_velocity: k1.angular_velocity
                + (k2.angular_velocity + k3.angular_velocity) * 2.0
                + k4.angular_velocity,
            legs,
        }
    }
}

/// Leg lengths, rates and forces at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegReadout {
    /// Joint-to-joint lengths `|l_i|`, m.
    pub lengths_m: [f64; LEGS],
    /// Length rates `l_dot_i`, m/s.
    pub rates_mps: [f64; LEGS],
    /// Forces and flows of each leg.
    pub outputs: [LegOutputs; LEGS],
}

/// Energy bookkeeping, J.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Energy {
    /// Kinetic energy of platform and moving leg parts.
    pub kinetic_j: f64,
    /// Gravitational potential energy (zero at z = 0 of {B}).
    pub gravity_j: f64,
    /// Compression energy of the oil in the twelve chambers.
    pub oil_j: f64,
    /// Elastic energy in the end-stop cushions.
    pub end_stop_j: f64,
}

impl Energy {
    /// The sum of all four.
    pub fn total_j(&self) -> f64 {
        self.kinetic_j + self.gravity_j + self.oil_j + self.end_stop_j
    }
}

/// Everything a logger wants from one instant of the plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantSnapshot {
    /// Simulated time, s.
    pub time_s: f64,
    /// Pose `q = [x, y, z, psi, theta, phi]`, m and rad.
    pub pose: [f64; 6],
    /// Pose rates `q_dot`, m/s and rad/s.
    pub pose_rates: [f64; 6],
    /// Leg lengths, m.
    pub leg_lengths_m: [f64; LEGS],
    /// Leg length rates, m/s.
    pub leg_rates_mps: [f64; LEGS],
    /// Strokes `|l| - l_min`, m (0 fully retracted; outside `[0, S]` in a cushion).
    pub stroke_m: [f64; LEGS],
    /// Cap-side pressures, Pa.
    pub p1_pa: [f64; LEGS],
    /// Rod-side pressures, Pa.
    pub p2_pa: [f64; LEGS],
    /// Spool positions, fraction of full opening.
    pub spool: [f64; LEGS],
    /// Net leg forces, N.
    pub force_n: [f64; LEGS],
    /// Pressure forces `A1 P1 - A2 P2`, N.
    pub hydraulic_force_n: [f64; LEGS],
    /// Valve commands being applied to the spools, V.
    pub command_v: [f64; LEGS],
}

/// Mass moments of a leg's moving parts along its axis: rod (about the platform
/// joint, towards the base) and barrel (about the base joint).
#[derive(Debug, Clone, Copy, PartialEq)]
struct LegMoments {
    /// Rod mass, first moment, second moment (+ own inertia).
    m0: f64,
    m1: f64,
    m2: f64,
    /// Barrel mass, first moment, second moment (+ own inertia).
    b0: f64,
    b1: f64,
    b2: f64,
}

impl LegMoments {
    fn new(l: &LegMasses) -> Self {
        let cr = l.rod_com_from_platform_joint_m;
        let cb = l.barrel_com_from_base_joint_m;
        LegMoments {
            m0: l.rod_mass_kg,
            m1: l.rod_mass_kg * cr,
            m2: l.rod_mass_kg * cr * cr + l.rod_inertia_about_com_kg_m2,
            b0: l.barrel_mass_kg,
            b1: l.barrel_mass_kg * cb,
            b2: l.barrel_mass_kg * cb * cb + l.barrel_inertia_about_com_kg_m2,
        }
    }

    fn is_zero(&self) -> bool {
        self.m0 == 0.0 && self.m2 == 0.0 && self.b2 == 0.0 && self.b1 == 0.0
    }
}

/// What one evaluation of the dynamics gives.
struct Eval {
    deriv: StateDerivative,
    readout: LegReadout,
}

/// Six 3-vectors, one per leg, stored by component (`[x; y; z]`, each a row
/// over the legs), so the legs' arithmetic runs as loops over six lanes that
/// the compiler vectorises.
type Lanes3 = [[f64; LEGS]; 3];

/// The six legs' geometry at a state, in {B}, by component: joint arms
/// `a_i = R p_i`, unit axes `n_i`, platform-joint velocities `u_i`, lengths,
/// their inverses and rates.
struct LegGeometry {
    arm: Lanes3,
    n: Lanes3,
    u: Lanes3,
    len: [f64; LEGS],
    inv_len: [f64; LEGS],
    rate: [f64; LEGS],
}

/// The legs' terms in the equations of motion, by component: the moving
/// parts' force `h_i` at the platform joint and its moment `a_i x h_i`, the
/// rotational Jacobian row `a_i x n_i`, and the point mass `mu_p` (all zero
/// without leg parts but `jr`).
struct LegTerms {
    h: Lanes3,
    arm_x_h: Lanes3,
    jr: Lanes3,
    mu_p: [f64; LEGS],
}

/// `a x b` lane by lane, in nalgebra's order of operations.
#[inline(always)]
fn cross_lanes(a: &Lanes3, b: &Lanes3) -> Lanes3 {
    let mut c = [[0.0; LEGS]; 3];
    for i in 0..LEGS {
        c[0][i] = a[1][i] * b[2][i] - a[2][i] * b[1][i];
        c[1][i] = a[2][i] * b[0][i] - a[0][i] * b[2][i];
        c[2][i] = a[0][i] * b[1][i] - a[1][i] * b[0][i];
    }
    c
}

/// Six vectors by component.
fn lanes(v: &[Vector3<f64>; LEGS]) -> Lanes3 {
    let mut out = [[0.0; LEGS]; 3];
    for (i, vi) in v.iter().enumerate() {
        for k in 0..3 {
            out[k][i] = vi[k];
        }
    }
    out
}

/// The equations of motion being accumulated: the generalized force
/// `[force; torque]`, and the mass matrix as its parts,
/// `[[(m + sum mu) I, -[s]x], [[s]x, I_O + sum mu (|a|^2 I - a a^T)]]`
/// with `s = m c + sum mu a` (`mass`, `s_vec`, `br`), plus the legs' rank-1
/// terms `k_i j_i j_i^T`, which [`Dynamics::factor_mass_matrix`] sums straight from
/// the legs' lanes.
struct Dynamics {
    force: Vector3<f64>,
    torque: Vector3<f64>,
    mass: f64,
    s_vec: Vector3<f64>,
    br: [f64; 6],
}

impl Dynamics {
    /// Adds each leg's point mass `mu_p` at its joint `a` (the moving
    /// parts; their rank-1 term is left to [`Dynamics::factor_mass_matrix`]),
    /// leg by leg in leg order. The per-leg products run over the six lanes.
    #[inline(always)]
    fn add_leg_masses(&mut self, geo: &LegGeometry, t: &LegTerms) {
        let arm = &geo.arm;
        let mu = &t.mu_p;
        let mut a2 = [0.0; LEGS];
        let mut sa = [[0.0; LEGS]; 3];
        let mut brl = [[0.0; LEGS]; 6];
        for i in 0..LEGS {
            let (ax, ay, az) = (arm[0][i], arm[1][i], arm[2][i]);
            a2[i] = ax * ax + ay * ay + az * az;
            for k in 0..3 {
                sa[k][i] = arm[k][i] * mu[i];
            }
            brl[0][i] = mu[i] * (a2[i] - ax * ax);
            brl[1][i] = mu[i] * ay * ax;
            brl[2][i] = mu[i] * (a2[i] - ay * ay);
            brl[3][i] = mu[i] * az * ax;
            brl[4][i] = mu[i] * az * ay;
            brl[5][i] = mu[i] * (a2[i] - az * az);
        }
        for i in 0..LEGS {
            self.mass += mu[i];
            for k in 0..3 {
                self.s_vec[k] += sa[k][i];
            }
            let br = &mut self.br;
            br[0] += brl[0][i];
            br[1] -= brl[1][i];
            br[2] += brl[2][i];
            br[3] -= brl[3][i];
            br[4] -= brl[4][i];
            br[5] += brl[5][i];
        }
    }

    /// Adds the legs' forces `f` along their axes `n` and (`with_mass`) the
    /// moving parts' terms `t`, leg by leg in leg order: the force `f n - h`
    /// and the moment `f (a x n) - a x h`. The per-leg products run over the
    /// six lanes; the sums keep leg order.
    #[inline(always)]
    fn add_leg_forces(
        &mut self,
        geo: &LegGeometry,
        t: &LegTerms,
        f: &[f64; LEGS],
        with_mass: bool,
    ) {
        let n = &geo.n;
        let mut nf = [[0.0; LEGS]; 3];
        let mut jrf = [[0.0; LEGS]; 3];
        for k in 0..3 {
            for i in 0..LEGS {
                nf[k][i] = n[k][i] * f[i];
                jrf[k][i] = t.jr[k][i] * f[i];
            }
        }
        for i in 0..LEGS {
            for k in 0..3 {
                self.force[k] += nf[k][i];
                self.torque[k] += jrf[k][i];
            }
            if with_mass {
                for k in 0..3 {
                    self.force[k] -= t.h[k][i];
                    self.torque[k] -= t.arm_x_h[k][i];
                }
            }
        }
    }

    /// Assembles the mass matrix (its lower triangle) from the parts added
    /// so far and factors it ([`ldlt_factor6`]). With leg parts (`with_legs`)
    /// each leg adds the rank-1 term
    /// `k j j^T` (`k = mu_a - mu_p`, `mu_a` the rod mass `m0`, `j` the leg's
    /// Jacobian row `[n; a x n]`), summed in leg order: leg by leg, the
    /// products `(k j_r) j_c` are added to the entries of each row at once.
    #[inline(always)]
    fn factor_mass_matrix(
        &self,
        with_legs: bool,
        geo: &LegGeometry,
        t: &LegTerms,
        m0: f64,
    ) -> MassFactor {
        let mut a = [[0.0f64; 6]; 6];
        if with_legs {
            let (n, jr) = (&geo.n, &t.jr);
            // Leg by leg: its Jacobian row j and k j, added to every entry
            // of the lower triangle (each entry's sum in leg order from 0).
            for i in 0..LEGS {
                let j = [n[0][i], n[1][i], n[2][i], jr[0][i], jr[1][i], jr[2][i]];
                let k = m0 - t.mu_p[i];
                for (r_, row) in a.iter_mut().enumerate() {
                    let kj = k * j[r_];
                    for (v, jc) in row.iter_mut().zip(j.iter()).take(r_ + 1) {
                        *v += kj * jc;
                    }
                }
            }
        }
        let (mass, s_vec, br) = (self.mass, self.s_vec, &self.br);
        a[0][0] += mass;
        a[1][1] += mass;
        a[2][2] += mass;
        // Lower-left block [s]x (rows: angular, columns: linear).
        a[3][1] -= s_vec.z;
        a[3][2] += s_vec.y;
        a[4][0] += s_vec.z;
        a[4][2] -= s_vec.x;
        a[5][0] -= s_vec.y;
        a[5][1] += s_vec.x;
        a[3][3] += br[0];
        a[4][3] += br[1];
        a[4][4] += br[2];
        a[5][3] += br[3];
        a[5][4] += br[4];
        a[5][5] += br[5];
        let (inv_d, ok) = ldlt_factor6(&mut a);
        MassFactor { l: a, inv_d, ok }
    }

    /// The accelerations `[v_dot; w_dot]` for the forces added so far, by the
    /// factored mass matrix `m` (all NaN if it is not positive definite).
    #[inline(always)]
    fn accelerations(&self, m: &MassFactor) -> [f64; 6] {
        let (f, t) = (self.force, self.torque);
        let mut acc = [f.x, f.y, f.z, t.x, t.y, t.z];
        ldlt_substitute6(&m.l, &m.inv_d, &mut acc);
        if m.ok { acc } else { [f64::NAN; 6] }
    }
}

/// The mass matrix factored by [`ldlt_factor6`]: the unit-lower factor, the
/// pivots' reciprocals, and whether all pivots were positive and finite.
struct MassFactor {
    l: [[f64; 6]; 6],
    inv_d: [f64; 6],
    ok: bool,
}

/// The simulated platform's physics (no sensors: see [`crate::SimRig`]).
#[derive(Debug, Clone)]
pub struct Plant {
    base_joints_m: [Vector3<f64>; LEGS],
    platform_joints_m: [Vector3<f64>; LEGS],
    min_length_m: f64,
    geometry: Geometry,
    gravity_m_s2: f64,
    mass_kg: f64,
    com_p_m: Vector3<f64>,
    inertia_origin_p: Matrix3<f64>,
    /// `platform_joints_m` and `base_joints_m` by component.
    platform_lanes: Lanes3,
    base_lanes: Lanes3,
    moments: LegMoments,
    hydraulics: [ActuatorParams; LEGS],
    models: [LegModel; LEGS],
    supply: [Supply; LEGS],
    supply_lost: [bool; LEGS],
    state: PlantState,
    command_v: [f64; LEGS],
    holding_command_v: [f64; LEGS],
    step_s: f64,
    steps: u64,
    scheme: IntegratorScheme,
    stiffness_limit: f64,
    substeps_taken: u64,
}

/// Largest number of RK4 sub-steps the stiffness guard splits one step into.
pub const MAX_SUBSTEPS: u32 = 32;

/// The largest `|dP/dt| / (P - P_v) h` a (sub-)step may take while a chamber
/// is below the cavitation knee (see [`Plant::stiffest_rate_1_s`]'s guard):
/// there the bulk modulus, and with it the chamber's rate, grows in
/// proportion to `P - P_v`, a change RK4 follows accurately only in small
/// steps. With 0.5 the PID's cavitating paper-sine run gives the same figures
/// at 1e-3 s as at 2e-4 s within 1 % (docs/plant.md).
pub const CAVITATION_LAMBDA_H: f64 = 0.5;

/// Default stiffness guard: the largest `|lambda| h` an RK4 (sub-)step may take.
/// Classical RK4 is stable on the negative real axis up to 2.785.
pub const DEFAULT_STIFFNESS_LIMIT: f64 = 2.5;

/// Factor a symmetric positive definite 6x6 `A` given by its lower triangle
/// (`a[row][col]`, `col <= row`) in place as `L D L^T` (no square roots): `a`
/// then holds the unit-lower factor `L`; returns the pivots' reciprocals and
/// `false` (leaving garbage) if a pivot is not positive or not finite. The
/// pivots are checked once at the end (a bad one only spoils numbers, which
/// are then thrown away), so the elimination runs without a branch.
#[inline(always)]
fn ldlt_factor6(a: &mut [[f64; 6]; 6]) -> ([f64; 6], bool) {
    let mut inv_d = [0.0; 6];
    let mut dd = [0.0; 6];
    let mut ok = true;
    for j in 0..6 {
        let mut v = [0.0; 6];
        let mut d = a[j][j];
        for k in 0..j {
            v[k] = a[j][k] * dd[k];
            d -= a[j][k] * v[k];
        }
        ok &= (d > 0.0) & (d < f64::INFINITY);
        let inv = 1.0 / d;
        dd[j] = d;
        inv_d[j] = inv;
        for i in (j + 1)..6 {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * v[k];
            }
            a[i][j] = s * inv;
        }
    }
    (inv_d, ok)
}

/// Solve `L D L^T x = b` in place (`l`, `inv_d` from [`ldlt_factor6`]): `b`
/// becomes `x`.
#[inline(always)]
fn ldlt_substitute6(l: &[[f64; 6]; 6], inv_d: &[f64; 6], b: &mut [f64; 6]) {
    for i in 0..6 {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * b[k];
        }
        b[i] = s;
    }
    for i in 0..6 {
        b[i] *= inv_d[i];
    }
    for i in (0..6).rev() {
        let mut s = b[i];
        for k in (i + 1)..6 {
            s -= l[k][i] * b[k];
        }
        b[i] = s;
    }
}

/// Rotation matrix of a (not necessarily unit) quaternion: exactly orthogonal.
#[inline]
fn rotation(q: &Quaternion<f64>) -> Matrix3<f64> {
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let s = 2.0 / (w * w + x * x + y * y + z * z);
    Matrix3::new(
        1.0 - s * (y * y + z * z),
        s * (x * y - w * z),
        s * (x * z + w * y),
        s * (x * y + w * z),
        1.0 - s * (x * x + z * z),
        s * (y * z - w * x),
        s * (x * z - w * y),
        s * (y * z + w * x),
        1.0 - s * (x * x + y * y),
    )
}

/// Euler angles `(psi, theta, phi)` of `R = Rz(phi) Ry(theta) Rx(psi)`.
fn euler_from_rotation(r: &Matrix3<f64>) -> (f64, f64, f64) {
    let psi = r[(2, 1)].atan2(r[(2, 2)]);
    let theta = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    let phi = r[(1, 0)].atan2(r[(0, 0)]);
    (psi, theta, phi)
}

/// Per-leg true hydraulics: the datasheet with this leg's deviations.
pub fn leg_hydraulics(datasheet: &ActuatorParams, plant: &PlantConfig) -> [ActuatorParams; LEGS] {
    let mut out = [*datasheet; LEGS];
    let d = &plant.hydraulics_per_leg;
    for (i, p) in out.iter_mut().enumerate() {
        p.valve.flow_gain_m3_s_per_sqrt_pa *= d.flow_gain_scale[i];
        p.internal_leakage_m3_s_per_pa *= d.leakage_scale[i];
        p.friction.coulomb_n *= d.coulomb_friction_scale[i];
    }
    out
}

impl Plant {
    /// A plant in a given state. `hydraulics` are the six legs' true parameters
    /// (see [`leg_hydraulics`]); `body` the platform + payload (about the
    /// platform origin, in {P}).
    pub fn from_state(
        geometry: &Geometry,
        gravity_m_s2: f64,
        body: &InertialParams,
        hydraulics: &[ActuatorParams; LEGS],
        leg_masses: &LegMasses,
        step_s: f64,
        state: PlantState,
    ) -> Result<Self, PlantError> {
        if !(step_s.is_finite() && step_s > 0.0 && step_s <= 1e-3) {
            return Err(PlantError::Invalid {
                key: "step_s",
                reason: format!("{step_s} s: must be in (0, 1e-3]"),
            });
        }
        if !(gravity_m_s2.is_finite() && gravity_m_s2 >= 0.0) {
            return Err(PlantError::Invalid {
                key: "gravity_m_s2",
                reason: format!("{gravity_m_s2}: must be finite and not negative"),
            });
        }
        body.check_physical().map_err(|e| PlantError::Invalid {
            key: "body",
            reason: e.to_string(),
        })?;
        for p in hydraulics {
            p.validate().map_err(|e| PlantError::Invalid {
                key: "hydraulics",
                reason: e.to_string(),
            })?;
        }
        let stroke = geometry.stroke();
        for p in hydraulics {
            if (p.cylinder.stroke_m - stroke.stroke_m()).abs() > 1e-9 {
                return Err(PlantError::Invalid {
                    key: "hydraulics.cylinder.stroke_m",
                    reason: format!(
                        "cylinder stroke {} m differs from the geometry's leg stroke {} m",
                        p.cylinder.stroke_m,
                        stroke.stroke_m()
                    ),
                });
            }
        }
        if !state.is_finite() {
            return Err(PlantError::Invalid {
                key: "state",
                reason: "not finite".into(),
            });
        }
        let mass = body.mass_kg();
        let com = body.com_m().unwrap_or_else(Vector3::zeros);
        let mut state = state;
        state.orientation = state.orientation.normalize();
        Ok(Plant {
            base_joints_m: *geometry.base_joints_m(),
            platform_joints_m: *geometry.platform_joints_m(),
            platform_lanes: lanes(geometry.platform_joints_m()),
            base_lanes: lanes(geometry.base_joints_m()),
            min_length_m: stroke.min_length_m,
            geometry: *geometry,
            gravity_m_s2,
            mass_kg: mass,
            com_p_m: com,
            inertia_origin_p: body.inertia_about_origin_kg_m2(),
            moments: LegMoments::new(leg_masses),
            hydraulics: *hydraulics,
            models: hydraulics.map(LegModel::new),
            supply: hydraulics.map(|p| p.supply),
            supply_lost: [false; LEGS],
            state,
            command_v: [0.0; LEGS],
            holding_command_v: [0.0; LEGS],
            step_s,
            steps: 0,
            scheme: IntegratorScheme::Rk4,
            stiffness_limit: DEFAULT_STIFFNESS_LIMIT,
            substeps_taken: 0,
        })
    }

    /// The platform at rest at `pose` in static equilibrium: chamber pressures
    /// that carry the weight of platform, payload and leg parts (at rest the two
    /// lands of each valve pass the same leakage flow, so `P1 + P2 = Ps + Pr`),
    /// spools at the small opening that feeds the leakage, and that opening held
    /// as the initial command ([`Plant::holding_command_v`]).
    pub fn at_rest(
        geometry: &Geometry,
        gravity_m_s2: f64,
        body: &InertialParams,
        hydraulics: &[ActuatorParams; LEGS],
        leg_masses: &LegMasses,
        step_s: f64,
        pose: &Pose,
    ) -> Result<Self, PlantError> {
        geometry.inverse_kinematics_in_stroke(pose)?;
        let rot = pose.rotation_base_from_platform();
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rot))
            .into_inner();
        let state = PlantState {
            position_m: pose.position_m,
            orientation: q,
            velocity_mps: Vector3::zeros(),
            angular_velocity_rad_s: Vector3::zeros(),
            legs: [LegState::default(); LEGS],
        };
        let mut plant = Plant::from_state(
            geometry,
            gravity_m_s2,
            body,
            hydraulics,
            leg_masses,
            step_s,
            state,
        )?;
        let forces = plant.static_leg_forces_n()?;
        for i in 0..LEGS {
            let p = &plant.hydraulics[i];
            let s = &plant.supply[i];
            let (p1, p2) = rest_pressures_pa(p, forces[i], s);
            let inside = |x: f64| x > s.return_pa && x < s.supply_pa;
            if !(inside(p1) && inside(p2)) {
                return Err(PlantError::CannotHold {
                    leg: i,
                    force_n: forces[i],
                });
            }
            let x = rest_spool(p, p1, p2, s).ok_or(PlantError::CannotHold {
                leg: i,
                force_n: forces[i],
            })?;
            plant.state.legs[i] = LegState::at_rest(x, p1, p2);
            plant.holding_command_v[i] = x * p.valve.command_full_scale_v;
        }
        plant.command_v = plant.holding_command_v;
        Ok(plant)
    }

    /// The leg forces `f` that hold the platform at rest at its current pose:
    /// `J^T f = -(gravity wrench of platform and leg parts)`, i.e.
    /// `f = (J L)^-T G` with `G` including the leg parts.
    pub fn static_leg_forces_n(&self) -> Result<[f64; LEGS], PlantError> {
        let r = rotation(&self.state.orientation);
        let g = self.gravity_m_s2;
        let ez = Vector3::z();
        let c = r * self.com_p_m;
        let mut jt = Matrix6::zeros();
        let mut force = ez * (self.mass_kg * g);
        let mut torque = c.cross(&ez) * (self.mass_kg * g);
        for i in 0..LEGS {
            let arm = r * self.platform_joints_m[i];
            let lv = self.state.position_m + arm - self.base_joints_m[i];
            let l = lv.norm();
            let n = lv / l;
            let jr = arm.cross(&n);
            for k in 0..3 {
                jt[(k, i)] = n[k];
                jt[(3 + k, i)] = jr[k];
            }
            let m = &self.moments;
            let il = 1.0 / l;
            let sig1 = m.m0 - (m.m1 - m.b1) * il;
            let h = n * (m.m0 * g * n.z) + (ez - n * n.z) * (g * sig1);
            force += h;
            torque += arm.cross(&h);
        }
        let rhs = Vector6::new(force.x, force.y, force.z, torque.x, torque.y, torque.z);
        let f = jt.lu().solve(&rhs).ok_or(PlantError::Singular)?;
        if !f.iter().all(|v| v.is_finite()) {
            return Err(PlantError::Singular);
        }
        Ok([f[0], f[1], f[2], f[3], f[4], f[5]])
    }

    /// Evaluate the dynamics at `x` with spool commands `cmd`: the
    /// derivative and the legs' readout.
    #[inline(always)]
    fn eval(&self, x: &PlantState, cmd: &[f64; LEGS]) -> Eval {
        let mut readout = LegReadout::default();
        let deriv = self.eval_parts(x, cmd, Some(&mut readout));
        Eval { deriv, readout }
    }

    /// The derivative alone (the RK4 stages after the first): no readout is
    /// built, so its stores are not paid four times a step.
    #[inline(always)]
    fn deriv(&self, x: &PlantState, cmd: &[f64; LEGS]) -> StateDerivative {
        self.eval_parts(x, cmd, None)
    }

    /// The derivative at `x` with spool commands `cmd`, and the legs'
    /// lengths, rates and outputs into `readout` if one is given.
    ///
    /// Written for speed (it runs four times per step): the legs' geometry,
    /// hydraulics and force/mass terms are three short loops, so the six legs'
    /// independent square roots and divisions overlap; the leg masses enter the
    /// mass matrix as point-mass blocks plus rank-1 updates. The helpers are
    /// inlined and work on fixed-size arrays (no allocation). This function
    /// itself is not inlined: its code (about 20 KB) is then one copy that
    /// the four stages share and that stays in the instruction cache, where
    /// four inlined copies (a step's RK4 and its first stage, about 130 KB)
    /// did not: 15-25 % less CPU time per step, the same results to the bit.
    #[inline(never)]
    fn eval_parts(
        &self,
        x: &PlantState,
        cmd: &[f64; LEGS],
        readout: Option<&mut LegReadout>,
    ) -> StateDerivative {
        let r = rotation(&x.orientation);
        let w = x.angular_velocity_rad_s;
        let geo = self.leg_geometry(x, &r);
        let mut dynamics = self.platform_dynamics(x, &r);
        let lm = &self.moments;
        let with_mass = !lm.is_zero();
        let terms = self.leg_terms(&geo, &w, with_mass);
        if with_mass {
            dynamics.add_leg_masses(&geo, &terms);
        }
        // The mass matrix is factored before the legs' hydraulics are
        // evaluated: they do not depend on each other, so the processor
        // overlaps the factor's chain of divisions with the legs' arithmetic.
        let mass = dynamics.factor_mass_matrix(with_mass, &geo, &terms, lm.m0);
        let (legs_d, forces) = self.leg_flows(x, &geo, cmd, readout);
        dynamics.add_leg_forces(&geo, &terms, &forces, with_mass);
        let acc = dynamics.accelerations(&mass);
        let q = x.orientation;
        let wq = Quaternion::new(0.0, w.x, w.y, w.z);
        StateDerivative {
            position: x.velocity_mps,
            orientation: wq * q * 0.5,
            velocity: Vector3::new(acc[0], acc[1], acc[2]),
            angular_velocity: Vector3::new(acc[3], acc[4], acc[5]),
            legs: legs_d,
        }
    }

    /// The six legs' geometry at `x` (`r` its rotation).
    #[inline(always)]
    fn leg_geometry(&self, x: &PlantState, r: &Matrix3<f64>) -> LegGeometry {
        let w = x.angular_velocity_rad_s;
        let v = x.velocity_mps;
        let d = x.position_m;
        let (p, b) = (&self.platform_lanes, &self.base_lanes);
        let mut arm = [[0.0; LEGS]; 3];
        let mut lv = [[0.0; LEGS]; 3];
        for k in 0..3 {
            let (r0, r1, r2) = (r[(k, 0)], r[(k, 1)], r[(k, 2)]);
            for i in 0..LEGS {
                arm[k][i] = r0 * p[0][i] + r1 * p[1][i] + r2 * p[2][i];
                lv[k][i] = d[k] + arm[k][i] - b[k][i];
            }
        }
        let mut len = [0.0; LEGS];
        let mut inv_len = [0.0; LEGS];
        for i in 0..LEGS {
            len[i] = (lv[0][i] * lv[0][i] + lv[1][i] * lv[1][i] + lv[2][i] * lv[2][i]).sqrt();
            inv_len[i] = 1.0 / len[i];
        }
        let mut n = [[0.0; LEGS]; 3];
        for k in 0..3 {
            for i in 0..LEGS {
                n[k][i] = lv[k][i] * inv_len[i];
            }
        }
        let wl = [[w.x; LEGS], [w.y; LEGS], [w.z; LEGS]];
        let mut u = cross_lanes(&wl, &arm);
        let mut rate = [0.0; LEGS];
        for k in 0..3 {
            for i in 0..LEGS {
                u[k][i] += v[k];
            }
        }
        for i in 0..LEGS {
            rate[i] = n[0][i] * u[0][i] + n[1][i] * u[1][i] + n[2][i] * u[2][i];
        }
        LegGeometry {
            arm,
            n,
            u,
            len,
            inv_len,
            rate,
        }
    }

    /// The legs' hydraulic derivatives and net forces at `x` with spool
    /// commands `cmd`; with a `readout`, the legs' lengths, rates and outputs
    /// (forces, flows) go there too.
    #[inline(always)]
    fn leg_flows(
        &self,
        x: &PlantState,
        geo: &LegGeometry,
        cmd: &[f64; LEGS],
        mut readout: Option<&mut LegReadout>,
    ) -> ([LegStateDerivative; LEGS], [f64; LEGS]) {
        let mut legs_d = [LegStateDerivative::default(); LEGS];
        let mut forces = [0.0; LEGS];
        for i in 0..LEGS {
            let (d, out) = self.models[i].derivatives(
                &x.legs[i],
                geo.len[i] - self.min_length_m,
                geo.rate[i],
                cmd[i],
                &self.supply[i],
            );
            legs_d[i] = d;
            forces[i] = out.force_n;
            if let Some(r) = readout.as_deref_mut() {
                r.outputs[i] = out;
            }
        }
        if let Some(r) = readout {
            r.lengths_m = geo.len;
            r.rates_mps = geo.rate;
        }
        (legs_d, forces)
    }

    /// The rigid platform alone (`r` its rotation): spatial inertia about its
    /// origin in {B}, bias and gravity.
    #[inline(always)]
    fn platform_dynamics(&self, x: &PlantState, r: &Matrix3<f64>) -> Dynamics {
        let w = x.angular_velocity_rad_s;
        let g = self.gravity_m_s2;
        let m = self.mass_kg;
        let ez = Vector3::z();
        let c = r * self.com_p_m;
        let io = r * self.inertia_origin_p * r.transpose();
        let mc = c * m;
        Dynamics {
            force: -ez * (m * g) - w.cross(&w.cross(&mc)),
            torque: -mc.cross(&ez) * g - w.cross(&(io * w)),
            mass: m,
            s_vec: mc,
            br: [
                io[(0, 0)],
                io[(1, 0)],
                io[(1, 1)],
                io[(2, 0)],
                io[(2, 1)],
                io[(2, 2)],
            ],
        }
    }

    /// The legs' rotational Jacobian rows and, with leg parts (`with_mass`),
    /// their moving parts' terms (`w` the angular velocity): the
    /// velocity-product and gravity force `h_i` at the platform joint, its
    /// moment, and the point mass `mu_p` they add there.
    #[inline(always)]
    fn leg_terms(&self, geo: &LegGeometry, w: &Vector3<f64>, with_mass: bool) -> LegTerms {
        let (n, arm) = (&geo.n, &geo.arm);
        let mut t = LegTerms {
            h: [[0.0; LEGS]; 3],
            arm_x_h: [[0.0; LEGS]; 3],
            jr: cross_lanes(arm, n),
            mu_p: [0.0; LEGS],
        };
        if !with_mass {
            return t;
        }
        let lm = &self.moments;
        let g = self.gravity_m_s2;
        let m2b2 = lm.m2 + lm.b2;
        let w2 = w.norm_squared();
        let (il, ldot, l) = (&geo.inv_len, &geo.rate, &geo.len);
        let mut e = [[0.0; LEGS]; 3];
        let mut kap = [[0.0; LEGS]; 3];
        let mut wa = [0.0; LEGS];
        for i in 0..LEGS {
            wa[i] = w.x * arm[0][i] + w.y * arm[1][i] + w.z * arm[2][i];
        }
        for k in 0..3 {
            for i in 0..LEGS {
                e[k][i] = (geo.u[k][i] - n[k][i] * ldot[i]) * il[i];
                // w x (w x a) = w (w . a) - a |w|^2
                kap[k][i] = w[k] * wa[i] - arm[k][i] * w2;
            }
        }
        let mut nk = [0.0; LEGS];
        let mut e2 = [0.0; LEGS];
        let mut sign = [0.0; LEGS];
        let mut sige = [0.0; LEGS];
        let mut gsig1 = [0.0; LEGS];
        for i in 0..LEGS {
            nk[i] = n[0][i] * kap[0][i] + n[1][i] * kap[1][i] + n[2][i] * kap[2][i];
            e2[i] = e[0][i] * e[0][i] + e[1][i] * e[1][i] + e[2][i] * e[2][i];
            t.mu_p[i] = lm.m0 - 2.0 * lm.m1 * il[i] + m2b2 * il[i] * il[i];
            gsig1[i] = g * (lm.m0 - (lm.m1 - lm.b1) * il[i]);
            sige[i] = 2.0 * ldot[i] * (lm.m1 * il[i] - m2b2 * il[i] * il[i]);
            sign[i] = lm.m0 * (l[i] * e2[i] + nk[i] + g * n[2][i]) - e2[i] * (lm.m0 * l[i] - lm.m1);
        }
        for k in 0..3 {
            let ez = if k == 2 { 1.0 } else { 0.0 };
            for i in 0..LEGS {
                let pk = kap[k][i] - n[k][i] * nk[i];
                let pez = ez - n[k][i] * n[2][i];
                t.h[k][i] = n[k][i] * sign[i] + e[k][i] * sige[i] + pk * t.mu_p[i] + pez * gsig1[i];
            }
        }
        t.arm_x_h = cross_lanes(arm, &t.h);
        t
    }

    /// The fastest decay rate of the hydraulics at the current state, 1/s: over
    /// the twelve chambers, `beta(P) / V * (dQ/dP + Ci)` with `dQ/dP` the slope of
    /// the open land's orifice law. It peaks (about 2.1e4 1/s for the reference
    /// leg) in a chamber at the end of the stroke, valve fully open, with a
    /// drop inside the laminar band (a leg stalled against a stop or a load):
    /// the stiffest point of the plant. The mechanical modes (up to about 100 Hz,
    /// 700 rad/s with the end-stop cushion) and the spool (500 rad/s) are far
    /// slower.
    pub fn stiffest_rate_1_s(&self) -> f64 {
        let r = rotation(&self.state.orientation);
        let mut lengths = [0.0; LEGS];
        for (i, l) in lengths.iter_mut().enumerate() {
            *l = (self.state.position_m + r * self.platform_joints_m[i] - self.base_joints_m[i])
                .norm();
        }
        self.stiffest_rate_above(0.0, &lengths)
    }

    /// [`Plant::stiffest_rate_1_s`], but legs whose cheap upper bound (the
    /// orifice slope at zero drop) is below `floor_1_s` are skipped (reported
    /// as 0): the guard only needs to know whether the worst leg exceeds it.
    fn stiffest_rate_above(&self, floor_1_s: f64, lengths_m: &[f64; LEGS]) -> f64 {
        let mut worst: f64 = 0.0;
        for i in 0..LEGS {
            let p = &self.hydraulics[i];
            let leg = &self.state.legs[i];
            let s = lengths_m[i] - self.min_length_m;
            let x = leg
                .spool_pos
                .clamp(-p.valve.spool_limit, p.valve.spool_limit);
            let k = p.valve.flow_gain_m3_s_per_sqrt_pa * x.abs();
            let band = p.valve.laminar_band_pa;
            let ci = p.internal_leakage_m3_s_per_pa;
            let beta = p.oil.bulk_modulus_pa;
            let (v1, v2) = (p.cap_volume_m3(s), p.rod_volume_m3(s));
            let max_slope = 1.25 / band.sqrt();
            let bound = beta / v1.min(v2) * (k * max_slope + ci);
            if bound <= floor_1_s {
                continue;
            }
            let sup = &self.supply[i];
            let (dp1, dp2) = if x >= 0.0 {
                (sup.supply_pa - leg.p1_pa, leg.p2_pa - sup.return_pa)
            } else {
                (leg.p1_pa - sup.return_pa, sup.supply_pa - leg.p2_pa)
            };
            let l1 = effective_bulk_modulus_pa(p, leg.p1_pa) / v1
                * (k * orifice_sqrt_slope(dp1, band) + ci);
            let l2 = effective_bulk_modulus_pa(p, leg.p2_pa) / v2
                * (k * orifice_sqrt_slope(dp2, band) + ci);
            worst = worst.max(l1).max(l2);
        }
        worst
    }

    /// The fastest relative pressure rate of the chambers below the cavitation
    /// knee, 1/s, `d` the derivative at the current state: below the knee
    /// `beta(P)` is proportional to `P - P_v`, so a chamber that fills or
    /// empties moves `ln(P - P_v)` at `|dP/dt| / (P - P_v)` (the distance taken
    /// at least the floor's `1e-3 (P_knee - P_v)`). 0 when no chamber is below
    /// the knee, which is all the shipped closed-loop runs but the PID's.
    fn cavitation_rate_1_s(&self, d: &StateDerivative) -> f64 {
        let mut worst: f64 = 0.0;
        for i in 0..LEGS {
            let o = &self.hydraulics[i].oil;
            let leg = &self.state.legs[i];
            let knee = o.cavitation_knee_pa;
            if leg.p1_pa >= knee && leg.p2_pa >= knee {
                continue;
            }
            let least = 1e-3 * (knee - o.vapour_pressure_pa);
            for (p, dp) in [(leg.p1_pa, d.legs[i].p1_pa), (leg.p2_pa, d.legs[i].p2_pa)] {
                if p < knee {
                    worst = worst.max(dp.abs() / (p - o.vapour_pressure_pa).max(least));
                }
            }
        }
        worst
    }

    /// The stiffness guard in use: the largest `|lambda| h` of one RK4 sub-step.
    pub fn stiffness_limit(&self) -> f64 {
        self.stiffness_limit
    }

    /// Set the stiffness guard (`f64::INFINITY` turns it off: a pure fixed-step
    /// RK4, which diverges at the stiffest point for steps above about 1.3e-4 s).
    pub fn set_stiffness_limit(&mut self, limit: f64) -> Result<(), PlantError> {
        if limit.is_nan() || limit <= 0.0 {
            return Err(PlantError::Invalid {
                key: "stiffness_limit",
                reason: format!("{limit}: must be positive"),
            });
        }
        self.stiffness_limit = limit;
        Ok(())
    }

    /// Sub-steps taken beyond one per step since construction (how often the
    /// stiffness guard split a step).
    pub fn extra_substeps(&self) -> u64 {
        self.substeps_taken
    }

    /// One RK4 step of size `h` from `x0`, whose derivative `k1` is given.
    fn rk4(&self, x0: &PlantState, k1: &StateDerivative, h: f64, cmd: &[f64; LEGS]) -> PlantState {
        let k2 = self.deriv(&x0.add_scaled(k1, 0.5 * h), cmd);
        let k3 = self.deriv(&x0.add_scaled(&k2, 0.5 * h), cmd);
        let k4 = self.deriv(&x0.add_scaled(&k3, h), cmd);
        let mut x1 = x0.add_scaled(&StateDerivative::weighted(k1, &k2, &k3, &k4), h / 6.0);
        self.finish_step(&mut x1);
        x1
    }

    /// The unit quaternion and the spool stops after a step.
    #[inline(always)]
    fn finish_step(&self, x1: &mut PlantState) {
        x1.orientation = x1.orientation.normalize();
        for (leg, p) in x1.legs.iter_mut().zip(self.hydraulics.iter()) {
            leg.project_spool(p);
        }
    }

    /// The number of equal sub-steps the stiffness guard asks for when the
    /// fastest pole times the step is `lambda_h` and the fastest cavitating
    /// chamber's relative rate times the step `cavitation_h` (1 if the guard
    /// is off).
    fn guard_substeps(&self, lambda_h: f64, cavitation_h: f64) -> u32 {
        let want = (lambda_h / self.stiffness_limit)
            .max(cavitation_h / CAVITATION_LAMBDA_H)
            .ceil();
        if want > 1.0 {
            if want < MAX_SUBSTEPS as f64 {
                want as u32
            } else {
                MAX_SUBSTEPS
            }
        } else {
            1
        }
    }

    /// One step of size `h` by classical RK4 from the plant's state, whose
    /// derivative is `k1` and leg lengths `lengths_m`, sub-stepped by the
    /// guard. Returns the new state and the number of sub-steps.
    fn rk4_step(
        &self,
        k1: &StateDerivative,
        lengths_m: &[f64; LEGS],
        h: f64,
        cmd: &[f64; LEGS],
    ) -> (PlantState, u32) {
        let mut n = 1u32;
        if self.stiffness_limit.is_finite() {
            let floor = self.stiffness_limit / h;
            let lambda = self.stiffest_rate_above(floor, lengths_m);
            n = self.guard_substeps(lambda * h, self.cavitation_rate_1_s(k1) * h);
        }
        let hs = h / n as f64;
        let mut x = self.rk4(&self.state, k1, hs, cmd);
        for _ in 1..n {
            let k1 = self.deriv(&x, cmd);
            x = self.rk4(&x, &k1, hs, cmd);
        }
        (x, n)
    }

    /// As [`Plant::rk4_step`] with the exponential RK4 scheme: each chamber's
    /// decay rate is frozen at the start of each sub-step.
    fn exp_rk4_step(
        &self,
        f0: &StateDerivative,
        lengths_m: &[f64; LEGS],
        h: f64,
        cmd: &[f64; LEGS],
    ) -> (PlantState, u32) {
        let rates = self.chamber_rates(&self.state, lengths_m);
        let mut n = 1u32;
        if self.stiffness_limit.is_finite() {
            let fastest = rates.iter().flatten().fold(0.0f64, |m, r| m.max(*r));
            n = self.guard_substeps(fastest * h, self.cavitation_rate_1_s(f0) * h);
        }
        let hs = h / n as f64;
        let mut x = self.exp_rk4(&self.state, f0, &rates, hs, cmd);
        for _ in 1..n {
            let e = self.eval(&x, cmd);
            let rates = self.chamber_rates(&x, &e.readout.lengths_m);
            x = self.exp_rk4(&x, &e.deriv, &rates, hs, cmd);
        }
        (x, n)
    }

    /// One exponential RK4 step of size `h` from `x0` (derivative `f0`):
    /// classical RK4 for the rigid body and the spools, Cox and Matthews'
    /// ETDRK4 for the twelve chamber pressures with their decay rates
    /// `rates` (`[cap, rod]` per leg) frozen over the step, written on the
    /// increment from `x0` (`N = f + lambda (P - P0)`; see
    /// `crate::exp_rk4`). Four derivative evaluations, like RK4.
    fn exp_rk4(
        &self,
        x0: &PlantState,
        f0: &StateDerivative,
        rates: &[[f64; 2]; LEGS],
        h: f64,
        cmd: &[f64; LEGS],
    ) -> PlantState {
        let w = rates.map(|r| r.map(|l| ExpWeights::new(l, h)));
        let n0 = pressure_rates(f0);
        let mut ya = x0.add_scaled(f0, 0.5 * h);
        set_pressures(&mut ya, x0, |i, j| w[i][j].half_phi1 * n0[i][j]);
        let fa = self.deriv(&ya, cmd);
        let na = shifted_rates(&fa, &ya, x0, &w);
        let mut yb = x0.add_scaled(&fa, 0.5 * h);
        set_pressures(&mut yb, x0, |i, j| w[i][j].half_phi1 * na[i][j]);
        let fb = self.deriv(&yb, cmd);
        let nb = shifted_rates(&fb, &yb, x0, &w);
        let za = pressures(&ya, x0);
        let mut yc = x0.add_scaled(&fb, h);
        set_pressures(&mut yc, x0, |i, j| {
            w[i][j].e_half * za[i][j] + w[i][j].half_phi1 * (2.0 * nb[i][j] - n0[i][j])
        });
        let fc = self.deriv(&yc, cmd);
        let nc = shifted_rates(&fc, &yc, x0, &w);
        let mut x1 = x0.add_scaled(&StateDerivative::weighted(f0, &fa, &fb, &fc), h / 6.0);
        set_pressures(&mut x1, x0, |i, j| {
            let c = &w[i][j];
            c.w1 * n0[i][j] + 2.0 * c.w2 * (na[i][j] + nb[i][j]) + c.w3 * nc[i][j]
        });
        self.finish_step(&mut x1);
        x1
    }

    /// The decay rate of each chamber pressure against the orifice it is open
    /// to at state `x` (leg lengths `lengths_m`), `[cap, rod]` per leg, 1/s:
    /// `beta(P) / V (Kq |x| phi'(dp) + Ci)`, as in
    /// [`Plant::stiffest_rate_1_s`].
    fn chamber_rates(&self, x: &PlantState, lengths_m: &[f64; LEGS]) -> [[f64; 2]; LEGS] {
        let mut out = [[0.0; 2]; LEGS];
        for i in 0..LEGS {
            let p = &self.hydraulics[i];
            let leg = &x.legs[i];
            let s = lengths_m[i] - self.min_length_m;
            let xs = leg
                .spool_pos
                .clamp(-p.valve.spool_limit, p.valve.spool_limit);
            let k = p.valve.flow_gain_m3_s_per_sqrt_pa * xs.abs();
            let band = p.valve.laminar_band_pa;
            let ci = p.internal_leakage_m3_s_per_pa;
            let sup = &self.supply[i];
            let (dp1, dp2) = if xs >= 0.0 {
                (sup.supply_pa - leg.p1_pa, leg.p2_pa - sup.return_pa)
            } else {
                (leg.p1_pa - sup.return_pa, sup.supply_pa - leg.p2_pa)
            };
            out[i][0] = effective_bulk_modulus_pa(p, leg.p1_pa) / p.cap_volume_m3(s)
                * (k * orifice_sqrt_slope(dp1, band) + ci);
            out[i][1] = effective_bulk_modulus_pa(p, leg.p2_pa) / p.rod_volume_m3(s)
                * (k * orifice_sqrt_slope(dp2, band) + ci);
        }
        out
    }

    /// One step of [`Plant::step_s`] with the held valve commands, by the
    /// plant's [`IntegratorScheme`] over the joint state, split into `n`
    /// equal sub-steps when the stiffness guard asks for it
    /// (`n = ceil(lambda_max h / limit)`, see [`Plant::stiffest_rate_1_s`]).
    /// Returns the legs' lengths, rates and forces at the start of the step
    /// (what the sensor models sample). If the step would produce a
    /// non-finite state it is undone and [`PlantError::Diverged`] returned.
    pub fn step(&mut self) -> Result<LegReadout, PlantError> {
        let h = self.step_s;
        let cmd = self.command_v;
        // The first stage does not depend on the step: evaluate it, then let the
        // guard choose the sub-step from the same geometry.
        let e1 = self.eval(&self.state, &cmd);
        let readout = e1.readout;
        let (x, n) = match self.scheme {
            IntegratorScheme::Rk4 => self.rk4_step(&e1.deriv, &readout.lengths_m, h, &cmd),
            IntegratorScheme::ExpRk4 => self.exp_rk4_step(&e1.deriv, &readout.lengths_m, h, &cmd),
        };
        // One sum is finite when every state is (the states are far from
        // overflow); only then is the search for the culprit needed.
        if let Some((state, leg)) = (!x.sum().is_finite())
            .then(|| x.first_non_finite())
            .flatten()
        {
            return Err(PlantError::Diverged {
                time_s: self.time_s(),
                state,
                leg,
            });
        }
        self.state = x;
        self.steps += 1;
        self.substeps_taken += u64::from(n - 1);
        Ok(readout)
    }

    /// The integration scheme in use.
    pub fn scheme(&self) -> IntegratorScheme {
        self.scheme
    }

    /// Choose the integration scheme (`integrator.scheme` of plant.toml; a
    /// plant built without a [`PlantConfig`] starts with
    /// [`IntegratorScheme::Rk4`]).
    pub fn set_scheme(&mut self, scheme: IntegratorScheme) {
        self.scheme = scheme;
    }

    /// Advance by `n` steps; stops at the first error (the state is then the
    /// last good one).
    pub fn advance_steps(&mut self, n: u32) -> Result<(), PlantError> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// Hold these spool commands (V) from now on. Values beyond the full-scale
    /// command are clamped; a NaN is refused and nothing changes.
    pub fn set_valve_commands_v(&mut self, command_v: &[f64; LEGS]) -> Result<(), PlantError> {
        if let Some(leg) = command_v.iter().position(|v| v.is_nan()) {
            return Err(PlantError::NonFiniteCommand { leg });
        }
        for i in 0..LEGS {
            let fs = self.hydraulics[i].valve.command_full_scale_v;
            self.command_v[i] = command_v[i].clamp(-fs, fs);
        }
        Ok(())
    }

    /// The spool commands being held, V.
    pub fn valve_commands_v(&self) -> &[f64; LEGS] {
        &self.command_v
    }

    /// The commands that hold the static equilibrium of [`Plant::at_rest`], V
    /// (zero for a plant built otherwise).
    pub fn holding_command_v(&self) -> &[f64; LEGS] {
        &self.holding_command_v
    }

    /// Lose (or restore) a leg's supply pressure: its valve's P port falls to the
    /// return pressure.
    pub fn set_supply_lost(&mut self, leg: usize, lost: bool) {
        if let (Some(s), Some(p), Some(flag)) = (
            self.supply.get_mut(leg),
            self.hydraulics.get(leg),
            self.supply_lost.get_mut(leg),
        ) {
            *flag = lost;
            s.supply_pa = if lost {
                p.supply.return_pa
            } else {
                p.supply.supply_pa
            };
        }
    }

    /// Which legs have lost their supply.
    pub fn supply_lost(&self) -> &[bool; LEGS] {
        &self.supply_lost
    }

    /// The pressure at each leg's valve P port now, Pa: the supply pressure,
    /// or the return pressure on a leg that has lost its supply.
    pub fn supply_pressures_pa(&self) -> [f64; LEGS] {
        self.supply.map(|s| s.supply_pa)
    }

    /// Integrator step, s.
    pub fn step_s(&self) -> f64 {
        self.step_s
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.step_s
    }

    /// The integrated state.
    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// Overwrite the integrated state (e.g. to perturb it in a test). Refused
    /// if not finite.
    pub fn set_state(&mut self, state: PlantState) -> Result<(), PlantError> {
        if !state.is_finite() {
            return Err(PlantError::Invalid {
                key: "state",
                reason: "not finite".into(),
            });
        }
        self.state = state;
        self.state.orientation = self.state.orientation.normalize();
        Ok(())
    }

    /// The six legs' true hydraulic parameters.
    pub fn hydraulics(&self) -> &[ActuatorParams; LEGS] {
        &self.hydraulics
    }

    /// The geometry.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// The rotation `base_from_platform`.
    pub fn rotation(&self) -> Matrix3<f64> {
        rotation(&self.state.orientation)
    }

    /// The pose `q = [x, y, z, psi, theta, phi]`.
    pub fn pose(&self) -> Pose {
        let (psi, theta, phi) = euler_from_rotation(&self.rotation());
        let d = self.state.position_m;
        Pose::new(d.x, d.y, d.z, psi, theta, phi)
    }

    /// The pose rates `q_dot = [v; T^-1 omega]` (NaN at pitch +-90 deg, where the
    /// Euler rates do not exist).
    pub fn pose_rates(&self) -> Vector6 {
        let t = self.pose().euler_rate_matrix();
        let v = self.state.velocity_mps;
        let eta = t.try_inverse().map_or(Vector3::repeat(f64::NAN), |ti| {
            ti * self.state.angular_velocity_rad_s
        });
        Vector6::new(v.x, v.y, v.z, eta.x, eta.y, eta.z)
    }

    /// The twist rate `[v_dot; omega_dot]` at the current state with the held
    /// commands (what the integrator integrates).
    pub fn twist_rate(&self) -> Vector6 {
        let d = self.deriv(&self.state, &self.command_v);
        Vector6::new(
            d.velocity.x,
            d.velocity.y,
            d.velocity.z,
            d.angular_velocity.x,
            d.angular_velocity.y,
            d.angular_velocity.z,
        )
    }

    /// Full time derivative of the state at the current state.
    pub fn state_derivative(&self) -> StateDerivative {
        self.deriv(&self.state, &self.command_v)
    }

    /// Strokes `|l| - l_min` of the six legs at the current state, m.
    pub fn strokes_m(&self) -> [f64; LEGS] {
        self.legs().lengths_m.map(|l| l - self.min_length_m)
    }

    /// Leg lengths, rates and forces at the current state (the same numbers
    /// as a step's readout; the platform's dynamics are not evaluated).
    pub fn legs(&self) -> LegReadout {
        let x = &self.state;
        let geo = self.leg_geometry(x, &rotation(&x.orientation));
        let mut readout = LegReadout::default();
        self.leg_flows(x, &geo, &self.command_v, Some(&mut readout));
        readout
    }

    /// Energies at the current state.
    pub fn energy(&self) -> Energy {
        let x = &self.state;
        let r = rotation(&x.orientation);
        let w = x.angular_velocity_rad_s;
        let v = x.velocity_mps;
        let g = self.gravity_m_s2;
        let c = r * self.com_p_m;
        let io = r * self.inertia_origin_p * r.transpose();
        let m = self.mass_kg;
        // 1/2 xi^T M_p xi.
        let mut kinetic =
            0.5 * m * v.norm_squared() + m * v.dot(&w.cross(&c)) + 0.5 * w.dot(&(io * w));
        let mut gravity = m * g * (x.position_m.z + c.z);
        let mut oil = 0.0;
        let mut stop = 0.0;
        let lm = &self.moments;
        for i in 0..LEGS {
            let arm = r * self.platform_joints_m[i];
            let b = self.base_joints_m[i];
            let lv = x.position_m + arm - b;
            let l = lv.norm();
            let n = lv / l;
            let u = v + w.cross(&arm);
            let ldot = n.dot(&u);
            let pu2 = (u - n * ldot).norm_squared();
            let il = 1.0 / l;
            let mu_p = lm.m0 - 2.0 * lm.m1 * il + (lm.m2 + lm.b2) * il * il;
            kinetic += 0.5 * (lm.m0 * ldot * ldot + mu_p * pu2);
            gravity += g * (lm.m0 * (b.z + l * n.z) - lm.m1 * n.z + lm.b0 * b.z + lm.b1 * n.z);
            let s = l - self.min_length_m;
            oil += oil_energy_j(&self.hydraulics[i], &x.legs[i], s);
            stop += end_stop_energy_j(&self.hydraulics[i], s);
        }
        Energy {
            kinetic_j: kinetic,
            gravity_j: gravity,
            oil_j: oil,
            end_stop_j: stop,
        }
    }

    /// A record of the current instant for logging.
    pub fn snapshot(&self) -> PlantSnapshot {
        let legs = self.legs();
        let q = self.pose().to_vector();
        let qd = self.pose_rates();
        let mut s = PlantSnapshot {
            time_s: self.time_s(),
            pose: [q[0], q[1], q[2], q[3], q[4], q[5]],
            pose_rates: [qd[0], qd[1], qd[2], qd[3], qd[4], qd[5]],
            leg_lengths_m: legs.lengths_m,
            leg_rates_mps: legs.rates_mps,
            stroke_m: legs.lengths_m.map(|l| l - self.min_length_m),
            p1_pa: [0.0; LEGS],
            p2_pa: [0.0; LEGS],
            spool: [0.0; LEGS],
            force_n: [0.0; LEGS],
            hydraulic_force_n: [0.0; LEGS],
            command_v: self.command_v,
        };
        for i in 0..LEGS {
            s.p1_pa[i] = self.state.legs[i].p1_pa;
            s.p2_pa[i] = self.state.legs[i].p2_pa;
            s.spool[i] = self.state.legs[i].spool_pos;
            s.force_n[i] = legs.outputs[i].force_n;
            s.hydraulic_force_n[i] = legs.outputs[i].hydraulic_force_n;
        }
        s
    }
}

/// The chamber pressures' rates of `d`, `[cap, rod]` per leg.
#[inline(always)]
fn pressure_rates(d: &StateDerivative) -> [[f64; 2]; LEGS] {
    d.legs.map(|l| [l.p1_pa, l.p2_pa])
}

/// The chamber pressures of `y` less those of `x0`, `[cap, rod]` per leg.
#[inline(always)]
fn pressures(y: &PlantState, x0: &PlantState) -> [[f64; 2]; LEGS] {
    let mut z = [[0.0; 2]; LEGS];
    for i in 0..LEGS {
        z[i] = [
            y.legs[i].p1_pa - x0.legs[i].p1_pa,
            y.legs[i].p2_pa - x0.legs[i].p2_pa,
        ];
    }
    z
}

/// The exponential scheme's remainder `N = f + lambda (P - P0)` of the
/// pressures at stage `y` with derivative `d`.
#[inline(always)]
fn shifted_rates(
    d: &StateDerivative,
    y: &PlantState,
    x0: &PlantState,
    w: &[[ExpWeights; 2]; LEGS],
) -> [[f64; 2]; LEGS] {
    let z = pressures(y, x0);
    let mut n = pressure_rates(d);
    for i in 0..LEGS {
        for j in 0..2 {
            n[i][j] += w[i][j].lambda * z[i][j];
        }
    }
    n
}

/// Sets the chamber pressures of `y` to those of `x0` plus `increment(leg,
/// chamber)` (chamber 0 the cap side, 1 the rod side).
#[inline(always)]
fn set_pressures(y: &mut PlantState, x0: &PlantState, increment: impl Fn(usize, usize) -> f64) {
    for i in 0..LEGS {
        y.legs[i].p1_pa = x0.legs[i].p1_pa + increment(i, 0);
        y.legs[i].p2_pa = x0.legs[i].p2_pa + increment(i, 1);
    }
}

/// Build the plant state for a pose and pose rates (Euler coordinates) with the
/// given leg states.
pub fn state_from_pose(pose: &Pose, pose_rates: &Vector6, legs: [LegState; LEGS]) -> PlantState {
    let rot = pose.rotation_base_from_platform();
    let w = pose.euler_rate_matrix() * Vector3::new(pose_rates[3], pose_rates[4], pose_rates[5]);
    PlantState {
        position_m: pose.position_m,
        orientation: UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rot))
            .into_inner(),
        velocity_mps: Vector3::new(pose_rates[0], pose_rates[1], pose_rates[2]),
        angular_velocity_rad_s: w,
        legs,
    }
}

impl Plant {
    /// Build from the three loaded configs. `pose` at rest in static
    /// equilibrium.
    pub fn from_configs_at_rest(
        platform: &stewart_kin::PlatformConfig,
        hydraulics: &ActuatorParams,
        plant: &PlantConfig,
        pose: &Pose,
    ) -> Result<Self, PlantError> {
        let mut p = Plant::at_rest(
            &platform.geometry,
            platform.gravity_m_s2,
            &platform.payload,
            &leg_hydraulics(hydraulics, plant),
            &plant.legs,
            plant.step_s,
            pose,
        )?;
        p.set_stiffness_limit(plant.stiffness_limit)?;
        p.set_scheme(plant.scheme);
        Ok(p)
    }
}
