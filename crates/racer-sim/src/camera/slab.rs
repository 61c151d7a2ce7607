//! Ray vs axis-aligned slab intervals for the object pass (branch-free so the chunked
//! loops vectorise).

/// The parameter interval where `origin + t·dir` lies within [lo, hi] on one axis (with
/// ±∞ when the ray is parallel and inside), `None` when parallel and outside.
#[inline(always)]
pub(super) fn slab_interval(origin: f32, dir: f32, lo: f32, hi: f32) -> Option<(f32, f32)> {
    if dir == 0.0 {
        return (lo <= origin && origin <= hi).then_some((f32::NEG_INFINITY, f32::INFINITY));
    }
    let inv = 1.0 / dir;
    let (t0, t1) = ((lo - origin) * inv, (hi - origin) * inv);
    Some(if t0 < t1 { (t0, t1) } else { (t1, t0) })
}

/// max and min by one comparison (maxss/minss), for values that are not NaN.
#[inline(always)]
pub(super) fn max(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}
#[inline(always)]
pub(super) fn min(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// [`slab_interval`] without branches: an empty interval (+∞, −∞) instead of `None`.
#[inline(always)]
pub(super) fn slab_interval_or_empty(origin: f32, dir: f32, lo: f32, hi: f32) -> (f32, f32) {
    let inv = 1.0 / dir;
    let (t0, t1) = ((lo - origin) * inv, (hi - origin) * inv);
    let (a, b) = if t0 < t1 { (t0, t1) } else { (t1, t0) };
    let inside = lo <= origin && origin <= hi;
    let (pa, pb) = if inside {
        (f32::NEG_INFINITY, f32::INFINITY)
    } else {
        (f32::INFINITY, f32::NEG_INFINITY)
    };
    if dir == 0.0 {
        (pa, pb)
    } else {
        (a, b)
    }
}
