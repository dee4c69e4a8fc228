//! Mamdani outputs: each fired conclusion clips (minimum) or scales (product)
//! its output term by the rule's strength, the clipped terms aggregate with an
//! S-norm, and the aggregated set is defuzzified over the output's range.
//!
//! Two ways to integrate, chosen by the file (`docs/fuzzy.md`):
//! - a **resolution** `n` (FLL `Centroid 200`): fuzzylite's semantics, the
//!   aggregated set sampled at the `n` midpoints `min + (i + 1/2) dx`;
//! - **none** (`.fis`, FLL without a number): exact for piecewise-linear terms
//!   (triangle, trapezoid, ramp, rectangle) under maximum or sum aggregation,
//!   the aggregated set being piecewise linear between the terms' corners,
//!   their clip points and the crossings of two clipped terms; any other case
//!   falls back to [`FALLBACK_RESOLUTION`] midpoints.
//!
//! Everything here works on slices the caller sized once: no allocation.

use alloc::vec;
use alloc::vec::Vec;

use num_traits::Float;

use crate::compiled::Compiled;
use crate::shape::{MAX_DISCRETE_POINTS, SNorm, Shape, TNorm};

/// Midpoints used without a file resolution when the exact integral does not
/// apply (fuzzylite 7's default resolution).
pub const FALLBACK_RESOLUTION: usize = 1000;

/// How the aggregated fuzzy set becomes a number.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integral {
    /// Centre of area, `int x mu / int mu` (`centroid`, `Centroid`).
    Centroid,
    /// The `x` splitting the area in halves (`bisector`, `Bisector`).
    Bisector,
    /// Mean of the points of maximum degree (`mom`, `MeanOfMaximum`).
    MeanOfMaximum,
    /// Smallest point of maximum degree (`som`, `SmallestOfMaximum`).
    SmallestOfMaximum,
    /// Largest point of maximum degree (`lom`, `LargestOfMaximum`).
    LargestOfMaximum,
}

/// A Mamdani system's inference settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Mamdani {
    /// How a rule's strength modifies its conclusion's term (MATLAB `min` or
    /// `prod`; fuzzylite allows any T-norm).
    pub implication: TNorm,
    /// How the modified terms of one output combine.
    pub aggregation: SNorm,
    /// The defuzzifier.
    pub integral: Integral,
    /// Sample points (fuzzylite's midpoint semantics), `None`: exact where
    /// possible (see the module documentation).
    pub resolution: Option<usize>,
}

impl Mamdani {
    /// Whether the exact integral applies to terms `shapes` (all piecewise
    /// linear, implication minimum or product, aggregation maximum or sum).
    pub(crate) fn exact_for<'a>(&self, mut shapes: impl Iterator<Item = &'a Shape>) -> bool {
        self.resolution.is_none()
            && matches!(self.implication, TNorm::Minimum | TNorm::Product)
            && matches!(self.aggregation, SNorm::Maximum | SNorm::UnboundedSum)
            && shapes.all(|s| s.is_piecewise_linear())
    }

    /// The sample count of the sampled path.
    pub(crate) fn samples(&self) -> usize {
        self.resolution.unwrap_or(FALLBACK_RESOLUTION).max(1)
    }
}

/// One activated term: the output term and the rule strength it carries.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Activated {
    pub shape: Shape,
    pub degree: f64,
}

/// Scratch for one defuzzification, sized by [`Scratch::new`].
#[derive(Debug)]
pub(crate) struct Scratch {
    /// Sampled aggregated degrees.
    samples: Vec<f64>,
    /// Breakpoints of the exact path.
    breaks: Vec<f64>,
    /// Crossings within one interval.
    cross: Vec<f64>,
    /// Per activated term: values at an interval's ends.
    ends: Vec<(f64, f64)>,
}

/// A clone keeps the capacities the exact path relies on.
impl Clone for Scratch {
    fn clone(&self) -> Self {
        let room = |v: &Vec<f64>| {
            let mut c = Vec::with_capacity(v.capacity());
            c.extend_from_slice(v);
            c
        };
        Scratch {
            samples: self.samples.clone(),
            breaks: room(&self.breaks),
            cross: room(&self.cross),
            ends: self.ends.clone(),
        }
    }
}

impl Scratch {
    /// Room for `n_samples` samples and `n_terms` activated terms at once.
    pub(crate) fn new(n_samples: usize, n_terms: usize) -> Scratch {
        Scratch {
            samples: vec![0.0; n_samples],
            // Per term: its corners and one clip point per edge.
            breaks: Vec::with_capacity(2 * MAX_DISCRETE_POINTS * n_terms + 2),
            cross: Vec::with_capacity(n_terms * n_terms.saturating_sub(1) / 2 + 1),
            ends: vec![(0.0, 0.0); n_terms],
        }
    }
}

#[inline]
fn implied(m: &Mamdani, mu: f64, degree: f64) -> f64 {
    m.implication.apply(mu, degree)
}

/// The defuzzified value of `terms` over `[min, max]`, NaN when the
/// aggregated set is empty (zero area or no maximum).
pub(crate) fn defuzzify(
    m: &Mamdani,
    terms: &[Activated],
    (min, max): (f64, f64),
    scratch: &mut Scratch,
) -> f64 {
    if terms.is_empty() || !(min.is_finite() && max.is_finite()) || min >= max {
        return f64::NAN;
    }
    if m.exact_for(terms.iter().map(|t| &t.shape)) && terms.len() <= scratch.ends.len() {
        exact(m, terms, (min, max), scratch)
    } else {
        // The scratch is sized for the system's largest resolution.
        let n = m.samples().min(scratch.samples.len());
        let y = scratch.samples.get_mut(..n).unwrap_or(&mut []);
        sampled(m, terms, (min, max), y)
    }
}

/// fuzzylite's midpoint sampling (`samples.len()` points).
fn sampled(m: &Mamdani, terms: &[Activated], (min, max): (f64, f64), y: &mut [f64]) -> f64 {
    let n = y.len();
    if n == 0 {
        return f64::NAN;
    }
    let dx = (max - min) / n as f64;
    aggregate_samples(m, terms, (min, max), dx, y);
    defuzzify_samples(m, min, dx, y)
}

/// Writes into `y` the aggregated implied set of `terms` at the midpoints
/// `min + (i + 0.5) dx` of `(min, max)`, each term only over the samples of
/// its support.
fn aggregate_samples(
    m: &Mamdani,
    terms: &[Activated],
    (min, max): (f64, f64),
    dx: f64,
    y: &mut [f64],
) {
    let n = y.len();
    y.iter_mut().for_each(|v| *v = 0.0);
    for t in terms {
        // Outside its support a term is 0, which no S-norm changes.
        let (lo, hi) = t.shape.support();
        let first = if lo <= min {
            0
        } else {
            (((lo - min) / dx - 0.5).floor().max(0.0) as usize).min(n)
        };
        let last = if hi >= max {
            n
        } else {
            (((hi - min) / dx + 0.5).ceil().max(0.0) as usize + 1).min(n)
        };
        let span = y.get_mut(first..last).unwrap_or(&mut []);
        let w = t.degree;
        match (Compiled::new(&t.shape), m.implication, m.aggregation) {
            // MATLAB's and fuzzylite's usual min-max on trapezoids and
            // triangles: branch-free, no dispatch per sample.
            (Some(c @ Compiled::Linear(_)), TNorm::Minimum, SNorm::Maximum) => {
                for (k, v) in span.iter_mut().enumerate() {
                    let x = min + ((first + k) as f64 + 0.5) * dx;
                    *v = v.max(c.degree(x).min(w));
                }
            }
            _ => {
                for (k, v) in span.iter_mut().enumerate() {
                    let x = min + ((first + k) as f64 + 0.5) * dx;
                    *v = m.aggregation.apply(*v, implied(m, t.shape.degree(x), w));
                }
            }
        }
    }
}

/// The defuzzified value (`m.integral`) of the sampled set `y` at the
/// midpoints `min + (i + 0.5) dx`.
fn defuzzify_samples(m: &Mamdani, min: f64, dx: f64, y: &[f64]) -> f64 {
    let x_of = |i: usize| min + (i as f64 + 0.5) * dx;
    match m.integral {
        Integral::Centroid => {
            let (mut a, mut mx) = (0.0, 0.0);
            for (i, v) in y.iter().enumerate() {
                a += v;
                mx += v * x_of(i);
            }
            mx / a
        }
        Integral::Bisector => {
            let total: f64 = y.iter().sum();
            let (mut cum, mut best, mut sum_x, mut count) = (0.0, f64::INFINITY, 0.0, 0usize);
            for (i, v) in y.iter().enumerate() {
                cum += v;
                let d = Float::abs(cum / total - 0.5);
                if d < best {
                    (best, sum_x, count) = (d, x_of(i), 1);
                } else if d == best {
                    sum_x += x_of(i);
                    count += 1;
                }
            }
            if count == 0 {
                f64::NAN
            } else {
                sum_x / count as f64
            }
        }
        Integral::MeanOfMaximum | Integral::SmallestOfMaximum | Integral::LargestOfMaximum => {
            let (mut ymax, mut first, mut last, mut sum_x, mut count) =
                (f64::NEG_INFINITY, f64::NAN, f64::NAN, 0.0, 0usize);
            for (i, &v) in y.iter().enumerate() {
                let x = x_of(i);
                if v > ymax {
                    (ymax, first, last, sum_x, count) = (v, x, x, x, 1);
                } else if v == ymax {
                    last = x;
                    sum_x += x;
                    count += 1;
                }
            }
            match m.integral {
                Integral::SmallestOfMaximum => first,
                Integral::LargestOfMaximum => last,
                _ => sum_x / count as f64,
            }
        }
    }
}

/// A piece of the aggregated set, linear from `(s, gs)` to `(e, ge)`.
#[derive(Clone, Copy)]
struct Piece {
    s: f64,
    e: f64,
    gs: f64,
    ge: f64,
}

/// The exact integral of a piecewise-linear aggregated set.
fn exact(m: &Mamdani, terms: &[Activated], range: (f64, f64), sc: &mut Scratch) -> f64 {
    collect_breaks(m, terms, range, &mut sc.breaks);
    let mut area = 0.0;
    let mut moment = 0.0;
    let mut ymax = f64::NEG_INFINITY;
    for_each_piece(m, terms, sc, |p| {
        let h = p.e - p.s;
        area += 0.5 * (p.gs + p.ge) * h;
        moment += h / 6.0 * (p.s * (2.0 * p.gs + p.ge) + p.e * (p.gs + 2.0 * p.ge));
        ymax = ymax.max(p.gs).max(p.ge);
    });
    match m.integral {
        Integral::Centroid => moment / area,
        Integral::Bisector => {
            if area.is_nan() || area <= 0.0 {
                return f64::NAN;
            }
            let (half, mut cum, mut out) = (0.5 * area, 0.0, f64::NAN);
            for_each_piece(m, terms, sc, |p| {
                let a = 0.5 * (p.gs + p.ge) * (p.e - p.s);
                if out.is_nan() && cum + a >= half && a > 0.0 {
                    // Area from s to s + t: gs t + (ge - gs) t^2 / (2h) = target.
                    let (h, target) = (p.e - p.s, half - cum);
                    let slope = (p.ge - p.gs) / h;
                    let root = Float::sqrt((p.gs * p.gs + 2.0 * slope * target).max(0.0));
                    let t = 2.0 * target / (p.gs + root);
                    out = p.s + t.clamp(0.0, h);
                }
                cum += a;
            });
            out
        }
        _ => maxima(m, terms, sc, ymax),
    }
}

/// Smallest, largest or mean point of maximum degree `ymax` (a plateau
/// counts by its length, isolated peaks by number when there is no plateau).
fn maxima(m: &Mamdani, terms: &[Activated], sc: &mut Scratch, ymax: f64) -> f64 {
    if ymax.is_nan() || ymax <= 0.0 {
        return f64::NAN;
    }
    let tol = 1e-12 * ymax.max(1.0);
    let at_max = |g: f64| g >= ymax - tol;
    let (mut first, mut last) = (f64::NAN, f64::NAN);
    let (mut len, mut len_x, mut peaks, mut peaks_x, mut last_peak) =
        (0.0, 0.0, 0usize, 0.0, f64::NAN);
    for_each_piece(m, terms, sc, |p| {
        for (x, g) in [(p.s, p.gs), (p.e, p.ge)] {
            if at_max(g) {
                if first.is_nan() {
                    first = x;
                }
                last = x;
                if x != last_peak {
                    peaks += 1;
                    peaks_x += x;
                    last_peak = x;
                }
            }
        }
        if at_max(p.gs) && at_max(p.ge) {
            len += p.e - p.s;
            len_x += 0.5 * (p.s + p.e) * (p.e - p.s);
        }
    });
    match m.integral {
        Integral::SmallestOfMaximum => first,
        Integral::LargestOfMaximum => last,
        _ if len > 0.0 => len_x / len,
        _ => peaks_x / peaks as f64,
    }
}

/// Every corner, clip point and range end of `terms` in `[min, max]`, sorted.
fn collect_breaks(m: &Mamdani, terms: &[Activated], (min, max): (f64, f64), b: &mut Vec<f64>) {
    b.clear();
    b.push(min);
    b.push(max);
    for t in terms {
        let (corners, n) = t.shape.corners();
        let clip = m.implication == TNorm::Minimum;
        for (k, &c) in corners.iter().enumerate().take(n) {
            push_inside(b, c, min, max);
            // Where an edge from corner k to k + 1 crosses the clip level.
            if let (true, Some(&d)) = (clip, corners.get(k + 1).filter(|_| k + 1 < n)) {
                let (mc, md) = (t.shape.degree(c), t.shape.degree(d));
                if (mc - t.degree) * (md - t.degree) < 0.0 {
                    push_inside(b, c + (t.degree - mc) / (md - mc) * (d - c), min, max);
                }
            }
        }
    }
    b.sort_unstable_by(f64::total_cmp);
    b.dedup();
}

fn push_inside(b: &mut Vec<f64>, x: f64, min: f64, max: f64) {
    if x > min && x < max && b.len() < b.capacity() {
        b.push(x);
    }
}

/// Calls `f` with every linear piece of the aggregated set, in order.
fn for_each_piece(m: &Mamdani, terms: &[Activated], sc: &mut Scratch, mut f: impl FnMut(Piece)) {
    let Scratch {
        breaks,
        cross,
        ends,
        ..
    } = sc;
    let ends = ends.get_mut(..terms.len()).unwrap_or(&mut []);
    for w in breaks.windows(2) {
        let &[l, r] = w else { continue };
        if r.is_nan() || r <= l {
            continue;
        }
        // Each term is linear inside (l, r): its values at l+ and r- from two
        // interior points (a vertical edge at l or r does not count).
        let (p1, p2) = (l + (r - l) / 3.0, l + 2.0 * (r - l) / 3.0);
        for (e, t) in ends.iter_mut().zip(terms) {
            let (v1, v2) = (
                implied(m, t.shape.degree(p1), t.degree),
                implied(m, t.shape.degree(p2), t.degree),
            );
            *e = (2.0 * v1 - v2, 2.0 * v2 - v1);
        }
        cross.clear();
        if m.aggregation == SNorm::Maximum {
            for (i, a) in ends.iter().enumerate() {
                for b in ends.iter().skip(i + 1) {
                    let (dl, dr) = (a.0 - b.0, a.1 - b.1);
                    if dl * dr < 0.0 && cross.len() < cross.capacity() {
                        cross.push(l + dl / (dl - dr) * (r - l));
                    }
                }
            }
            cross.sort_unstable_by(f64::total_cmp);
        }
        let value = |x: f64| {
            let u = (x - l) / (r - l);
            ends.iter().fold(0.0, |acc, e| {
                m.aggregation.apply(acc, e.0 + (e.1 - e.0) * u)
            })
        };
        let mut s = l;
        let mut gs = value(l);
        for &x in cross.iter().chain(core::iter::once(&r)) {
            if x <= s {
                continue;
            }
            let ge = value(x);
            f(Piece { s, e: x, gs, ge });
            (s, gs) = (x, ge);
        }
    }
}
