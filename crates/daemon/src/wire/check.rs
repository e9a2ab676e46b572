//! The receiver's checks of a payload, in place: its layout, then every
//! value, without allocating.

use std::mem::size_of;

use bytemuck::Pod;

use super::DecodeError;
use super::records::{Counts, PayloadHead, PayloadView, WireComponent};

fn malformed(what: impl Into<String>) -> DecodeError {
    DecodeError::Malformed(what.into())
}

/// Cuts a section of `n` records out of `bytes` at `at`.
fn section<T: Pod>(bytes: &[u8], at: usize, n: usize) -> Result<&[T], DecodeError> {
    bytemuck::try_cast_slice(&bytes[at..at + n * size_of::<T>()]).map_err(|_| DecodeError::Misaligned)
}

/// Checks a payload where it lies and returns typed slices over it.
///
/// Layout: the counts fit the length exactly; each track's components (at
/// least one) and sources follow the previous track's; the label order is a
/// strictly increasing walk through the labels (so they are distinct); zero
/// padding; source kinds 1 or 2; contributor names UTF-8, zero-padded.
/// Values: existence in [0, 1], positive finite weights, finite means and
/// covariances, every covariance symmetric (to 1e-9 of its largest entry)
/// and positive definite (its Cholesky factorisation exists). Every test
/// is written so that a NaN fails it.
pub fn check_payload(bytes: &[u8]) -> Result<PayloadView<'_>, DecodeError> {
    if !(bytes.as_ptr() as usize).is_multiple_of(8) {
        return Err(DecodeError::Misaligned);
    }
    let head_len = size_of::<PayloadHead>();
    if bytes.len() < head_len {
        return Err(malformed(format!(
            "{} bytes, shorter than the payload head",
            bytes.len()
        )));
    }
    let head: PayloadHead = bytemuck::pod_read_unaligned(&bytes[..head_len]);
    let counts = Counts {
        tracks: head.tracks as usize,
        components: head.components as usize,
        sources: head.sources as usize,
        contributors: head.contributors as usize,
    };
    let at = counts.sections().filter(|s| s.end <= bytes.len()).ok_or_else(|| {
        malformed(format!(
            "the head's counts {head:?} need more than {} bytes",
            bytes.len()
        ))
    })?;
    if at.end < bytes.len() {
        return Err(DecodeError::Trailing(bytes.len() - at.end));
    }
    let v = PayloadView {
        tracks: section(bytes, at.tracks, counts.tracks)?,
        label_order: section(bytes, at.order, counts.tracks)?,
        components: section(bytes, at.components, counts.components)?,
        sources: section(bytes, at.sources, counts.sources)?,
        contributors: section(bytes, at.contributors, counts.contributors)?,
    };
    if counts.tracks % 2 == 1 && section::<u32>(bytes, at.order + 4 * counts.tracks, 1)? != [0] {
        return Err(malformed("label order padding is not zero"));
    }
    check_structure(&v)?;
    check_label_order(&v)?;
    check_values(&v)?;
    Ok(v)
}

/// Ranges of components and sources, source kinds, names.
fn check_structure(v: &PayloadView<'_>) -> Result<(), DecodeError> {
    let (mut components, mut sources) = (0usize, 0usize);
    for t in v.tracks {
        if t.first_component as usize != components || t.first_source as usize != sources {
            return Err(malformed(format!(
                "track {:?}: its components or sources do not follow the previous track's",
                t.label
            )));
        }
        if t.components == 0 {
            return Err(DecodeError::BadTrack {
                label: t.label,
                what: "no components".into(),
            });
        }
        components += t.components as usize;
        sources += t.sources as usize;
        if components > v.components.len() || sources > v.sources.len() {
            return Err(malformed(format!("track {:?}: records past the section", t.label)));
        }
    }
    if components != v.components.len() || sources != v.sources.len() {
        return Err(malformed("records that belong to no track"));
    }
    if let Some(s) = v.sources.iter().find(|s| s.kind != 1 && s.kind != 2) {
        return Err(malformed(format!("source kind {}", s.kind)));
    }
    for name in v.contributors {
        let (text, bytes) = (name.as_bytes(), name.to_bytes());
        if std::str::from_utf8(text).is_err() || bytes[text.len()..].iter().any(|&b| b != 0) {
            return Err(malformed("a contributor name is not zero-padded UTF-8"));
        }
    }
    Ok(())
}

/// How far from the scenario's region a track may lie, and how uncertain
/// it may be, for a fusion node to take it.
///
/// With `L` the region's larger side: every component's position within the
/// region grown by [`Bounds::REGION_MULTIPLE`]` · L` on every side, and every
/// variance on the covariance's diagonal at most `(REGION_MULTIPLE · L)²`
/// (m² for positions, m²/s² for velocities). A target that far out, or
/// that uncertain, has left any sensor's reach many scans ago: such a track
/// is a fault or a lie, refused with its message like a NaN.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    x: [f64; 2],
    y: [f64; 2],
    variance: f64,
}

impl Bounds {
    /// How many of the region's larger side a track may be outside it.
    pub const REGION_MULTIPLE: f64 = 10.0;

    pub fn around(region: &labelfuse::models::Region) -> Self {
        let side = (region.x[1] - region.x[0]).max(region.y[1] - region.y[0]);
        let reach = Self::REGION_MULTIPLE * side;
        Self {
            x: [region.x[0] - reach, region.x[1] + reach],
            y: [region.y[0] - reach, region.y[1] + reach],
            variance: reach * reach,
        }
    }

    /// Every component of `v` within the bounds, or the first track that is not.
    pub fn check(&self, v: &PayloadView<'_>) -> Result<(), DecodeError> {
        for t in v.tracks {
            for (k, c) in v.components_of(t).iter().enumerate() {
                let [px, py, ..] = c.mean;
                let bad = |what: String| DecodeError::BadTrack { label: t.label, what };
                if !((self.x[0]..=self.x[1]).contains(&px) && (self.y[0]..=self.y[1]).contains(&py)) {
                    return Err(bad(format!(
                        "component {k}: position ({px:e}, {py:e}) m is more than {} region sides outside the region",
                        Self::REGION_MULTIPLE
                    )));
                }
                if let Some(d) = [0, 5, 10, 15]
                    .into_iter()
                    .map(|i| c.cov[i])
                    .find(|&d| d.is_nan() || d > self.variance)
                {
                    return Err(bad(format!(
                        "component {k}: variance {d:e} above the ceiling {:e} ({}² region sides²)",
                        self.variance,
                        Self::REGION_MULTIPLE
                    )));
                }
            }
        }
        Ok(())
    }
}

/// Labels strictly increase along the order: distinct labels, no allocation.
fn check_label_order(v: &PayloadView<'_>) -> Result<(), DecodeError> {
    let n = v.tracks.len();
    let mut previous: Option<[u32; 2]> = None;
    for &i in v.label_order {
        let label = v
            .tracks
            .get(i as usize)
            .map(|t| t.label)
            .ok_or_else(|| malformed(format!("label order names track {i} of {n}")))?;
        match previous {
            Some(p) if p == label => return Err(DecodeError::DuplicateLabel(label)),
            Some(p) if p > label => return Err(malformed("the label order does not increase")),
            _ => previous = Some(label),
        }
    }
    Ok(())
}

/// Whether every value is finite: a NaN or an infinity has every exponent
/// bit set. Branch-free, so the compiler vectorises it.
fn all_finite(values: &[f64]) -> bool {
    const EXPONENT: u64 = 0x7ff0_0000_0000_0000;
    values
        .iter()
        .fold(true, |ok, v| ok & (v.to_bits() & EXPONENT != EXPONENT))
}

/// Existence, weights, finiteness and positive definiteness. The
/// components are checked four at a time ([`valid_x4`]); only when a check
/// fails is the first failing one looked for, to name it.
fn check_values(v: &PayloadView<'_>) -> Result<(), DecodeError> {
    let existences_ok = v.tracks.iter().all(|t| (0.0..=1.0).contains(&t.existence));
    if existences_ok && all_valid(v.components) {
        return Ok(());
    }
    for t in v.tracks {
        let bad = |what: String| DecodeError::BadTrack { label: t.label, what };
        if !(0.0..=1.0).contains(&t.existence) {
            return Err(bad(format!("existence {} outside [0, 1]", t.existence)));
        }
        for (k, c) in v.components_of(t).iter().enumerate() {
            if !(c.weight.is_finite() && c.weight > 0.0) {
                return Err(bad(format!("component {k}: weight {}", c.weight)));
            }
            if !(all_finite(&c.mean) & all_finite(&c.cov)) {
                return Err(bad(format!("component {k}: value not finite")));
            }
            if !is_spd(&c.cov) {
                return Err(bad(format!(
                    "component {k}: covariance not symmetric positive definite"
                )));
            }
        }
    }
    unreachable!("a failed check names its component")
}

/// Whether every component is valid, four at a time; with AVX2 when the
/// processor has it (one instruction per operation on the four lanes, where
/// the baseline x86-64 target has two-lane SSE2).
fn all_valid(components: &[WireComponent]) -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2, checked just above.
        return unsafe { all_valid_avx2(components) };
    }
    all_valid_portable(components)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn all_valid_avx2(components: &[WireComponent]) -> bool {
    all_valid_portable(components)
}

#[inline(always)]
fn all_valid_portable(components: &[WireComponent]) -> bool {
    let mut chunks = components.chunks_exact(4);
    let ok = chunks
        .by_ref()
        .fold(true, |ok, c| ok & valid_x4([&c[0], &c[1], &c[2], &c[3]]));
    ok & chunks.remainder().iter().all(|c| valid_x4([c; 4]))
}

/// Four lanes of f64, one per component: written lane by lane so that the
/// compiler turns each operation into one vector instruction.
type Lanes = [f64; 4];

#[inline(always)]
fn lanes(f: impl Fn(usize) -> f64) -> Lanes {
    std::array::from_fn(f)
}

/// Whether all four components are valid: positive finite weight, finite
/// mean and covariance, covariance symmetric positive definite.
#[inline(always)]
fn valid_x4(c: [&WireComponent; 4]) -> bool {
    let values_ok = c.iter().fold(true, |ok, c| {
        ok & (c.weight > 0.0) & c.weight.is_finite() & all_finite(&c.mean) & all_finite(&c.cov)
    });
    values_ok & spd_x4([&c[0].cov, &c[1].cov, &c[2].cov, &c[3].cov])
}

/// Whether a finite row-major 4 × 4 matrix is symmetric to 1e-9 of its
/// largest entry and positive definite.
///
/// Positive definite: every pivot `d_j` of its factorisation `A = L D Lᵀ`
/// (from the lower triangle) is positive, where
/// `d_j = a_jj − Σ_{k<j} l_jk² d_k` and `l_ij = (a_ij − Σ_{k<j} l_ik l_jk d_k) / d_j`:
/// the squares of the Cholesky factor's diagonal, without the square roots.
/// The largest entry of a positive definite matrix is on its diagonal
/// (`a_ij² < a_ii a_jj`), so the tolerance is taken from the diagonal; a
/// matrix whose largest entry is off the diagonal fails the factorisation
/// either way.
pub fn is_spd(a: &[f64; 16]) -> bool {
    spd_x4([a; 4])
}

/// [`is_spd`] of four matrices at once, without branches (a pivot that is
/// zero or negative makes the later ones meaningless, not the answer
/// wrong: every pivot must be positive).
#[inline(always)]
fn spd_x4(a: [&[f64; 16]; 4]) -> bool {
    let entry = |i: usize| lanes(|l| a[l][i]);
    let diag = [entry(0), entry(5), entry(10), entry(15)];
    let tol = lanes(|l| 1e-9 * diag.iter().fold(0.0f64, |m, d| m.max(d[l].abs())));
    let mut ok = true;
    for (u, lo) in [(1, 4), (2, 8), (3, 12), (6, 9), (7, 13), (11, 14)] {
        let (a, b) = (entry(u), entry(lo));
        ok &= (0..4).fold(true, |ok, l| ok & ((a[l] - b[l]).abs() <= tol[l]));
    }
    let (a10, a20, a30, a21, a31, a32) = (entry(4), entry(8), entry(12), entry(9), entry(13), entry(14));
    // One division per pivot, its reciprocal shared by the column.
    let d0 = diag[0];
    let r0 = lanes(|l| 1.0 / d0[l]);
    let l10 = lanes(|l| a10[l] * r0[l]);
    let l20 = lanes(|l| a20[l] * r0[l]);
    let l30 = lanes(|l| a30[l] * r0[l]);
    let d1 = lanes(|l| diag[1][l] - l10[l] * l10[l] * d0[l]);
    let r1 = lanes(|l| 1.0 / d1[l]);
    let l21 = lanes(|l| (a21[l] - l20[l] * l10[l] * d0[l]) * r1[l]);
    let l31 = lanes(|l| (a31[l] - l30[l] * l10[l] * d0[l]) * r1[l]);
    let d2 = lanes(|l| diag[2][l] - l20[l] * l20[l] * d0[l] - l21[l] * l21[l] * d1[l]);
    let l32 = lanes(|l| (a32[l] - l30[l] * l20[l] * d0[l] - l31[l] * l21[l] * d1[l]) / d2[l]);
    let d3 = lanes(|l| diag[3][l] - l30[l] * l30[l] * d0[l] - l31[l] * l31[l] * d1[l] - l32[l] * l32[l] * d2[l]);
    for d in [d0, d1, d2, d3] {
        ok &= (0..4).fold(true, |ok, l| ok & (d[l] > 0.0));
    }
    ok
}
