//! Forward kinematics: the pose from six leg lengths, by Newton-Raphson on (1)
//! with the analytic Jacobian `J L`, damped (Levenberg-Marquardt) only when a
//! full Newton step fails to reduce the residual.

use crate::{Geometry, LEGS, LegState, Lu6, Matrix6, Pose, Vector6};

/// Settings of the forward-kinematics iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FkOptions {
    /// Converged when every leg-length residual `| |l_i(q)| - l_i |` is at most
    /// this, metres (at least `1e-13`: below that rounding decides).
    pub tolerance_m: f64,
    /// Iteration cap (Jacobian evaluations), at least 1.
    pub max_iterations: u32,
}

impl Default for FkOptions {
    /// `tolerance_m = 1e-10`, `max_iterations = 30`. Warm starts 10 ms apart
    /// converge in 2-3 iterations, cold starts across the workspace in 3-4.
    fn default() -> Self {
        Self {
            tolerance_m: 1e-10,
            max_iterations: 30,
        }
    }
}

/// A converged forward-kinematics solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FkSolution {
    /// The pose found.
    pub pose: Pose,
    /// Inverse kinematics at that pose (its `jacobian_l()` is ready for use).
    pub legs: LegState,
    /// Jacobian evaluations used (0 if the initial guess already fitted).
    pub iterations: u32,
    /// Largest leg-length residual at the solution, metres.
    pub residual_m: f64,
}

/// Why forward kinematics found no pose. Leg numbers are 0-based in the fields
/// and 1-based in the messages.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FkError {
    /// NaN or infinity in the leg lengths or the initial guess.
    #[error("forward kinematics: {what} contains NaN or infinity")]
    NonFinite {
        /// "leg lengths" or "initial pose".
        what: &'static str,
    },
    /// A leg length is zero or negative.
    #[error("forward kinematics: leg {} length {length_m} m is not positive", .leg + 1)]
    NonPositiveLength {
        /// 0-based leg index.
        leg: usize,
        /// The length given, metres.
        length_m: f64,
    },
    /// Tolerance below `1e-13` m or not finite, or zero iterations allowed.
    #[error(
        "forward kinematics options are unusable: tolerance {tolerance_m} m (need finite, >= 1e-13), {max_iterations} iterations (need >= 1)"
    )]
    InvalidOptions {
        /// The tolerance given, metres.
        tolerance_m: f64,
        /// The iteration cap given.
        max_iterations: u32,
    },
    /// The iteration stalled at a least-squares minimum that does not fit the
    /// lengths: no pose near the initial guess has these six legs (they are
    /// inconsistent, e.g. a corrupted sensor, or describe an unreachable
    /// assembly).
    #[error(
        "forward kinematics: the leg lengths describe no pose (best fit misses leg {} by {:.3} mm after {iterations} iterations)",
        .leg + 1, 1e3 * .residual_m
    )]
    NoPose {
        /// 0-based leg with the largest residual at the best fit.
        leg: usize,
        /// That residual, metres.
        residual_m: f64,
        /// Iterations used.
        iterations: u32,
    },
    /// Two legs cannot both have their lengths: the distance between their
    /// platform joints (fixed by the rigid platform) is outside the range the
    /// two legs allow from their base joints. A pose is impossible; checked
    /// when the iteration fails (a converged iteration meets the condition to
    /// within twice the tolerance), and reported before the iteration's own
    /// error.
    #[error(
        "forward kinematics: the leg lengths describe no pose: legs {} and {} put their platform joints {:.4} m to {:.4} m apart, but the platform holds them {:.4} m apart",
        .first + 1, .second + 1, .min_distance_m, .max_distance_m, .platform_distance_m
    )]
    IncompatibleLegs {
        /// 0-based index of the first leg.
        first: usize,
        /// 0-based index of the second leg.
        second: usize,
        /// Distance between their platform joints, metres.
        platform_distance_m: f64,
        /// Least distance the two legs allow, metres.
        min_distance_m: f64,
        /// Greatest distance the two legs allow, metres.
        max_distance_m: f64,
    },
    /// The iteration cap was reached while still improving.
    #[error(
        "forward kinematics did not converge in {iterations} iterations (largest residual {residual_m:.3e} m, tolerance {tolerance_m:.1e} m)"
    )]
    NotConverged {
        /// Iterations used.
        iterations: u32,
        /// Largest leg-length residual reached, metres.
        residual_m: f64,
        /// The tolerance asked for, metres.
        tolerance_m: f64,
    },
}

/// Damping is abandoned (stall) beyond this multiple of the mean diagonal of `A^T A`.
const MAX_DAMPING: f64 = 1e10;
/// Damping restarts at this multiple of the mean diagonal.
const START_DAMPING: f64 = 1e-4;
/// Damped retries within one iteration.
const MAX_RETRIES: u32 = 30;
/// Relative gradient `|A^T r| / (|A| |r|)` below which the residual is stationary.
const STATIONARY: f64 = 1e-6;
/// Relative decrease of the squared residual below which a step made no progress.
const STALL_DECREASE: f64 = 1e-6;
/// Steps without progress in a row that count as a stall.
const STALL_ITERATIONS: u32 = 3;

impl FkError {
    /// True for the errors that mean "these leg lengths fit no pose"
    /// ([`FkError::NoPose`], [`FkError::IncompatibleLegs`],
    /// [`FkError::NonPositiveLength`]), as opposed to bad input or a failure to converge.
    pub fn is_no_pose(&self) -> bool {
        matches!(
            self,
            FkError::NoPose { .. }
                | FkError::IncompatibleLegs { .. }
                | FkError::NonPositiveLength { .. }
        )
    }
}

/// The options and the leg lengths usable (finite, positive).
fn check_inputs(leg_lengths_m: &Vector6, options: &FkOptions) -> Result<(), FkError> {
    let FkOptions {
        tolerance_m,
        max_iterations,
    } = *options;
    if !(tolerance_m.is_finite() && tolerance_m >= 1e-13 && max_iterations >= 1) {
        return Err(FkError::InvalidOptions {
            tolerance_m,
            max_iterations,
        });
    }
    if !leg_lengths_m.iter().all(|l| l.is_finite()) {
        return Err(FkError::NonFinite {
            what: "leg lengths",
        });
    }
    if let Some(leg) = leg_lengths_m.iter().position(|&l| l <= 0.0) {
        return Err(FkError::NonPositiveLength {
            leg,
            length_m: leg_lengths_m[leg],
        });
    }
    Ok(())
}

/// Jacobian evaluations and residual of a forward-kinematics solution
/// ([`FkWarmStart::advance`]: the solution itself is in the warm start).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FkStats {
    /// Jacobian evaluations used (0 if the initial guess already fitted).
    pub iterations: u32,
    /// Largest leg-length residual at the solution, metres.
    pub residual_m: f64,
}

/// A forward-kinematics warm start: a solved pose with its inverse
/// kinematics, `J L` and the LU factors of `J L`, made together (so the
/// factors always belong to the pose). The leg forces at the pose solve with
/// [`FkWarmStart::jl_lu`]; the next solve ([`FkWarmStart::advance`] in place,
/// or [`Geometry::forward_kinematics_warm`]) starts from it without an
/// inverse kinematics or a factorisation.
///
/// It holds three leg buffers: the pose's, and two the iteration writes its
/// trial steps into, so that an accepted step is an index, not a copy, and
/// the pose's legs stay intact until a solve succeeds.
#[derive(Debug, Clone, Copy)]
pub struct FkWarmStart {
    pose: Pose,
    legs: [LegState; 3],
    /// Which of `legs` belongs to `pose`.
    current: usize,
    jl: Matrix6,
    lu: Lu6,
}

impl PartialEq for FkWarmStart {
    /// The same pose, legs, `J L` and factors (the trial buffers aside).
    fn eq(&self, other: &Self) -> bool {
        self.pose == other.pose
            && self.legs() == other.legs()
            && self.jl == other.jl
            && self.lu == other.lu
    }
}

impl FkWarmStart {
    /// The warm start at a solution (one `J L` and one factorisation).
    pub fn from_solution(solution: &FkSolution) -> Self {
        let jl = solution.legs.jacobian_l();
        Self {
            pose: solution.pose,
            legs: [solution.legs; 3],
            current: 0,
            jl,
            lu: Lu6::new(&jl),
        }
    }

    /// Become the warm start at `solution`, in place (what
    /// [`FkWarmStart::from_solution`] makes, without moving a new one here).
    pub fn set_solution(&mut self, solution: &FkSolution) {
        self.pose = solution.pose;
        self.legs[self.current] = solution.legs;
        self.set_factors();
    }

    /// `J L` and its factors at the current legs.
    fn set_factors(&mut self) {
        self.legs[self.current].jacobian_l_into(&mut self.jl);
        self.lu.factor(&self.jl);
    }

    /// Forward kinematics of `leg_lengths_m` from this warm start, in place:
    /// on success the warm start is the solution, its legs, `J L` and
    /// factors, the same to the bit as [`FkWarmStart::set_solution`] of
    /// [`Geometry::forward_kinematics_warm`]'s solution, without a solution
    /// moved; on an error (those of [`Geometry::forward_kinematics`]) it is
    /// left as it was.
    pub fn advance(
        &mut self,
        geometry: &Geometry,
        leg_lengths_m: &Vector6,
        options: &FkOptions,
    ) -> Result<FkStats, FkError> {
        check_inputs(leg_lengths_m, options)?;
        if !self.pose.is_finite() {
            return Err(FkError::NonFinite {
                what: "initial pose",
            });
        }
        let q = self.pose.to_vector();
        let mut it = Iterate::new(q, &mut self.legs, self.current, leg_lengths_m);
        let stats = geometry.solve(leg_lengths_m, &mut it, Some(&self.lu), options)?;
        let (q, current) = (it.q, it.current);
        self.pose = Pose::from_vector(&q);
        self.current = current;
        self.set_factors();
        Ok(stats)
    }

    /// The pose.
    pub fn pose(&self) -> &Pose {
        &self.pose
    }

    /// Inverse kinematics at the pose.
    pub fn legs(&self) -> &LegState {
        &self.legs[self.current]
    }

    /// `J L` at the pose.
    pub fn jl(&self) -> &Matrix6 {
        &self.jl
    }

    /// The LU factors of `J L` at the pose.
    pub fn jl_lu(&self) -> &Lu6 {
        &self.lu
    }
}

fn amax_index(r: &Vector6) -> (usize, f64) {
    let mut best = (0, 0.0);
    for (i, v) in r.iter().enumerate() {
        if v.abs() > best.1 {
            best = (i, v.abs());
        }
    }
    best
}

/// The Newton iterate: `q`, its inverse kinematics `bufs[current]`, the
/// residual `r = |l(q)| - l` and `cost = |r|^2`. Trial steps go to a buffer
/// that is neither the current one nor `keep` (the start's), so accepting one
/// moves an index and the start's legs survive a failed solve.
struct Iterate<'a> {
    q: Vector6,
    bufs: &'a mut [LegState; 3],
    current: usize,
    keep: usize,
    r: Vector6,
    cost: f64,
    /// Scratch for an iteration's `J L` and its factors.
    jacobian: Matrix6,
    lu: Lu6,
}

impl<'a> Iterate<'a> {
    /// Start at `q` whose legs are `bufs[current]`, towards `target`.
    fn new(q: Vector6, bufs: &'a mut [LegState; 3], current: usize, target: &Vector6) -> Self {
        let r = bufs[current].lengths_m - target;
        Self {
            q,
            bufs,
            current,
            keep: current,
            cost: r.norm_squared(),
            r,
            jacobian: Matrix6::zeros(),
            lu: Lu6::ZERO,
        }
    }

    fn legs(&self) -> &LegState {
        &self.bufs[self.current]
    }

    /// The buffer a trial step may write.
    fn spare(&self) -> usize {
        if self.current == self.keep {
            (self.current + 1) % 3
        } else {
            3 - self.current - self.keep
        }
    }
}

/// A stationary point of the squared residual with a residual left: a
/// least-squares minimum that fits no pose.
struct Stationary;

/// The Levenberg-Marquardt step `-(A^T A + damping s I)^-1 A^T r` (`s` the
/// mean diagonal of `A^T A`, cached in `normal` with `A^T r` for the
/// iteration's retries), `None` if it is not finite, [`Stationary`] if the
/// gradient vanishes.
fn damped_step(
    a: &Matrix6,
    r: &Vector6,
    normal: &mut Option<(Matrix6, Vector6, f64)>,
    damping: f64,
) -> Result<Option<Vector6>, Stationary> {
    let (ata, atr, scale) = *normal.get_or_insert_with(|| {
        let ata = a.tr_mul(a);
        let scale = (ata.trace() / LEGS as f64).max(f64::MIN_POSITIVE);
        (ata, a.tr_mul(r), scale)
    });
    if atr.amax() <= STATIONARY * a.amax() * r.amax() {
        return Err(Stationary);
    }
    Ok((ata + Matrix6::identity() * (damping * scale))
        .cholesky()
        .map(|c| c.solve(&(-atr)))
        .filter(|s| s.iter().all(|v| v.is_finite())))
}

impl Geometry {
    /// Forward kinematics: the pose whose legs have `leg_lengths_m`, by
    /// Newton-Raphson from `initial_guess` (warm start: pass the previous pose).
    ///
    /// Each iteration solves `(J L) dq = -(|l(q)| - l)` by LU and takes the full
    /// step if it lowers the residual; otherwise it damps the step
    /// (Levenberg-Marquardt) until it does. Errors are distinct:
    /// [`FkError::NonFinite`], [`FkError::NonPositiveLength`],
    /// [`FkError::IncompatibleLegs`] (checked when the iteration fails),
    /// [`FkError::NoPose`] (stalled with a residual: the legs describe no pose
    /// near the guess) and [`FkError::NotConverged`] (iteration cap).
    ///
    /// The solution is the assembly nearest the guess; angles are not wrapped.
    /// Stroke limits are not applied (see [`Geometry::check_stroke`]). No allocation.
    pub fn forward_kinematics(
        &self,
        leg_lengths_m: &Vector6,
        initial_guess: &Pose,
        options: &FkOptions,
    ) -> Result<FkSolution, FkError> {
        check_inputs(leg_lengths_m, options)?;
        let bad_guess = FkError::NonFinite {
            what: "initial pose",
        };
        if !initial_guess.is_finite() {
            return Err(bad_guess);
        }
        let mut bufs = [LegState::default(); 3];
        self.inverse_kinematics_into(initial_guess, &mut bufs[0])
            .map_err(|_| bad_guess)?;
        self.solution(
            leg_lengths_m,
            initial_guess.to_vector(),
            bufs,
            None,
            options,
        )
    }

    /// [`Geometry::forward_kinematics`] from a warm start that carries its
    /// inverse kinematics and the LU factors of its `J L` (the previous
    /// solution's, which served its leg forces): the first Newton step needs
    /// neither, and the result is the same to the bit as from `warm.pose()`.
    /// [`FkWarmStart::advance`] does the same in place.
    pub fn forward_kinematics_warm(
        &self,
        leg_lengths_m: &Vector6,
        warm: &FkWarmStart,
        options: &FkOptions,
    ) -> Result<FkSolution, FkError> {
        check_inputs(leg_lengths_m, options)?;
        if !warm.pose.is_finite() {
            return Err(FkError::NonFinite {
                what: "initial pose",
            });
        }
        let bufs = [*warm.legs(), LegState::default(), LegState::default()];
        let q = warm.pose.to_vector();
        self.solution(leg_lengths_m, q, bufs, Some(&warm.lu), options)
    }

    /// The iteration from `q` (legs `bufs[0]`), as a solution.
    fn solution(
        &self,
        leg_lengths_m: &Vector6,
        q: Vector6,
        mut bufs: [LegState; 3],
        guess_lu: Option<&Lu6>,
        options: &FkOptions,
    ) -> Result<FkSolution, FkError> {
        let mut it = Iterate::new(q, &mut bufs, 0, leg_lengths_m);
        let stats = self.solve(leg_lengths_m, &mut it, guess_lu, options)?;
        Ok(FkSolution {
            pose: Pose::from_vector(&it.q),
            legs: *it.legs(),
            iterations: stats.iterations,
            residual_m: stats.residual_m,
        })
    }

    /// The iteration, and when it fails the necessary condition on the leg
    /// pairs, so that lengths no pose can have are reported as
    /// [`FkError::IncompatibleLegs`]. (A solution within the tolerance meets
    /// that condition to within twice the tolerance, so a converged iteration
    /// needs no check.)
    fn solve(
        &self,
        leg_lengths_m: &Vector6,
        it: &mut Iterate<'_>,
        guess_lu: Option<&Lu6>,
        options: &FkOptions,
    ) -> Result<FkStats, FkError> {
        self.newton(leg_lengths_m, it, guess_lu, options)
            .or_else(|e| {
                self.check_leg_pairs(leg_lengths_m)?;
                Err(e)
            })
    }

    /// Newton-Raphson from `it` until every residual is within the
    /// tolerance; the first step from `guess_lu` (the factors of `J L` at the
    /// start) if given.
    fn newton(
        &self,
        target: &Vector6,
        it: &mut Iterate<'_>,
        guess_lu: Option<&Lu6>,
        options: &FkOptions,
    ) -> Result<FkStats, FkError> {
        let FkOptions {
            tolerance_m,
            max_iterations,
        } = *options;
        let mut damping = 0.0;
        let mut stalled = 0;
        for iteration in 0..max_iterations {
            let (worst, residual_m) = amax_index(&it.r);
            if residual_m <= tolerance_m {
                return Ok(FkStats {
                    iterations: iteration,
                    residual_m,
                });
            }
            let no_pose = FkError::NoPose {
                leg: worst,
                residual_m,
                iterations: iteration + 1,
            };
            let cost_before = it.cost;
            let lu = guess_lu.filter(|_| iteration == 0);
            let accepted = self
                .iterate_once(target, it, lu, &mut damping)
                .map_err(|Stationary| no_pose)?;
            // Accepted steps that no longer lower the residual measurably mean
            // the same: a minimum with a residual left.
            if accepted && it.cost > (1.0 - STALL_DECREASE) * cost_before {
                stalled += 1;
            } else {
                stalled = 0;
            }
            if !accepted || stalled >= STALL_ITERATIONS {
                return Err(no_pose);
            }
        }
        let (_, residual_m) = amax_index(&it.r);
        if residual_m <= tolerance_m {
            return Ok(FkStats {
                iterations: max_iterations,
                residual_m,
            });
        }
        Err(FkError::NotConverged {
            iterations: max_iterations,
            residual_m,
            tolerance_m,
        })
    }

    /// One iteration: the full Newton step (from `guess_lu`, or a new
    /// factorisation of `J L`) if `damping` is zero, else damped steps with
    /// growing damping, until a step lowers the residual. Whether one did.
    fn iterate_once(
        &self,
        target: &Vector6,
        it: &mut Iterate<'_>,
        guess_lu: Option<&Lu6>,
        damping: &mut f64,
    ) -> Result<bool, Stationary> {
        // `J L` only if a factorisation or a damped step needs it (in place:
        // `have_jacobian` says whether `it.jacobian` holds this iteration's);
        // the normal equations only if a damped step does.
        let mut have_jacobian = false;
        let mut normal = None;
        for _ in 0..MAX_RETRIES {
            if !have_jacobian && (*damping != 0.0 || guess_lu.is_none()) {
                it.bufs[it.current].jacobian_l_into(&mut it.jacobian);
                have_jacobian = true;
            }
            let step = if *damping == 0.0 {
                // LU with partial pivoting; refuses an exactly singular
                // matrix and a non-finite step.
                match guess_lu {
                    Some(lu) => lu.solve(&(-it.r)),
                    None => {
                        it.lu.factor(&it.jacobian);
                        it.lu.solve(&(-it.r))
                    }
                }
            } else {
                damped_step(&it.jacobian, &it.r, &mut normal, *damping)?
            };
            if step.is_some_and(|step| self.try_step(target, it, &step)) {
                *damping = if *damping < START_DAMPING {
                    0.0
                } else {
                    *damping * 0.1
                };
                return Ok(true);
            }
            *damping = if *damping == 0.0 {
                START_DAMPING
            } else {
                *damping * 10.0
            };
            if *damping > MAX_DAMPING {
                break;
            }
        }
        Ok(false)
    }

    /// Take `step` if the legs at `q + step` lower the residual.
    fn try_step(&self, target: &Vector6, it: &mut Iterate<'_>, step: &Vector6) -> bool {
        let trial_q = it.q + step;
        let spare = it.spare();
        let trial = &mut it.bufs[spare];
        if self
            .inverse_kinematics_into(&Pose::from_vector(&trial_q), trial)
            .is_err()
        {
            return false;
        }
        let trial_r = trial.lengths_m - target;
        let trial_cost = trial_r.norm_squared();
        if trial_cost >= it.cost {
            return false;
        }
        it.q = trial_q;
        it.current = spare;
        it.r = trial_r;
        it.cost = trial_cost;
        true
    }

    /// The necessary condition on every pair of legs `i, j`: the platform joints
    /// `p_i, p_j` lie on spheres of radii `l_i, l_j` about `b_i, b_j`, so their
    /// distance is between `max(0, d_b - l_i - l_j, |l_i - l_j| - d_b)` and
    /// `d_b + l_i + l_j`, `d_b = |b_i - b_j|`; it must equal `|p_i - p_j|`.
    fn check_leg_pairs(&self, l: &Vector6) -> Result<(), FkError> {
        let mut pairs = self.pair_distances_m.iter();
        for first in 0..LEGS {
            for second in first + 1..LEGS {
                let Some(&[d_b, d_p]) = pairs.next() else {
                    return Ok(());
                };
                let (li, lj) = (l[first], l[second]);
                let min_distance_m = (d_b - li - lj).max((li - lj).abs() - d_b).max(0.0);
                let max_distance_m = d_b + li + lj;
                if d_p < min_distance_m || d_p > max_distance_m {
                    return Err(FkError::IncompatibleLegs {
                        first,
                        second,
                        platform_distance_m: d_p,
                        min_distance_m,
                        max_distance_m,
                    });
                }
            }
        }
        Ok(())
    }

    /// Forward kinematics cold-started from the home pose.
    pub fn forward_kinematics_from_home(
        &self,
        leg_lengths_m: &Vector6,
        options: &FkOptions,
    ) -> Result<FkSolution, FkError> {
        self.forward_kinematics(leg_lengths_m, &self.home, options)
    }
}
