//! The spring half of the fast step: tensions, breaking and shrink of one contiguous run of
//! springs whose ends lie in x/y lanes.

use std::ops::Range;

/// The rest lengths of a run of springs.
#[derive(Clone, Copy)]
pub(super) enum Rest<'a> {
    /// Every spring at this rest length (a grid whose rest lengths were never changed spring
    /// by spring); the caller writes their shrink.
    Uniform(f32),
    /// Each spring its own: the targets αL0 and the shrink factor Δt·s.
    PerSpring(&'a [f32], f32),
}

/// One contiguous run of springs: spring `i` joins point `(ax[i], ay[i])` to `(bx[i], by[i])`.
pub(super) struct Ends<'a> {
    pub ax: &'a [f32],
    pub ay: &'a [f32],
    pub bx: &'a [f32],
    pub by: &'a [f32],
}

/// The state of a run of springs, its slices all of the run's length.
pub(super) struct RunState<'a> {
    pub rest_lengths: &'a mut [f32],
    pub alive: &'a mut [bool],
    pub stiffness: &'a [f32],
    pub limit: &'a [f32],
    /// Written: each spring's tension per unit length `k(ℓ − L)/ℓ`, 0 for a dead spring.
    pub tension: &'a mut [f32],
    /// Scratch: 1 where the spring broke in this step.
    pub flags: &'a mut [u8],
}

/// One spring from `a` to `a + (dx, dy)` at rest length `r`: its tension per unit length
/// `k(ℓ − L)/ℓ` (0 when it is dead, breaks now, or has zero length), and whether it breaks now
/// (alive, and its strain `(ℓ − L)/L` at least `limit`).
///
/// The strain test is written `ℓ − L ≥ ε_T·L` (the same for `L > 0`), which costs a product
/// instead of a division; the two can round differently when the strain is within an ulp of
/// `ε_T`, like the kernel's summation order (see the module docs).
#[inline(always)]
pub(super) fn tension_of(dx: f32, dy: f32, r: f32, k: f32, limit: f32, alive: bool) -> (f32, bool) {
    let l = (dx * dx + dy * dy).sqrt();
    let stretch = l - r;
    let breaks = alive & (stretch >= limit * r);
    let live = alive & !breaks;
    let t = if live & (l > 0.0) {
        k * stretch / l
    } else {
        0.0
    };
    (t, breaks)
}

/// Runs one run of springs: the strain test (a spring at or past its breaking strain dies this
/// step and gives no force), each live spring's tension, then, for per-spring rest lengths,
/// their shrink (uniform ones are written by the caller, a whole band at once). Pushes the
/// indices of springs that broke, `first + i`, onto `breaks` in order.
///
/// One branch-free loop that LLVM vectorizes; it flags the springs that break in `flags`, which
/// are only walked when one did.
///
/// The run is the first `n` springs of `state` and `ends`. Where they are longer (`CHUNK`
/// values, for a run of uniform rest lengths shorter than that), the values past `n` belong
/// to other springs: they are read, and their tensions and flags computed, so that the run is
/// one constant-length vector loop instead of scalar code, but nothing of theirs is written
/// back (uniform rest lengths are not written here) and their flags are ignored. The caller
/// restores whatever of its tension buffer the extra values overwrote.
#[inline(always)]
pub(super) fn run_springs(
    ends: Ends<'_>,
    mut state: RunState<'_>,
    rest: Rest<'_>,
    first: usize,
    n: usize,
    breaks: &mut Vec<u32>,
) {
    let len = state.tension.len();
    let any = match rest {
        // Padded past the run to one constant-length chunk (see above).
        Rest::Uniform(r) if len > n => {
            spring_loop::<false>(&ends, &mut state, 0..CHUNK, r, &[], 0.0);
            any_flag(&state.flags[..n])
        }
        Rest::Uniform(r) => {
            // The vectorized loop over whole chunks, then the last CHUNK springs again as one
            // more (their results depend only on inputs the loop does not write).
            let (main, tail) = split_for_tail(n);
            let mut any = spring_loop::<false>(&ends, &mut state, main, r, &[], 0.0);
            if let Some(tail) = tail {
                any |= spring_loop::<false>(&ends, &mut state, tail, r, &[], 0.0);
            }
            any
        }
        Rest::PerSpring(target, rate) => {
            spring_loop::<true>(&ends, &mut state, 0..n, 0.0, target, rate)
        }
    };
    if any {
        // Chunks with no flag set are skipped with one vectorized test each.
        for (c, chunk) in state.flags[..n].chunks(32).enumerate() {
            if any_flag(chunk) {
                for (i, _) in chunk.iter().enumerate().filter(|&(_, &f)| f != 0) {
                    let i = 32 * c + i;
                    state.alive[i] = false;
                    breaks.push((first + i) as u32);
                }
            }
        }
    }
}

/// Whether any flag is set: one branch-free OR over the bytes, which vectorizes.
#[inline(always)]
fn any_flag(flags: &[u8]) -> bool {
    flags.iter().fold(0, |any, &f| any | f) != 0
}

/// Values per chunk of the vectorized loops: one AVX-512 vector, two AVX2 ones, four SSE ones.
pub(super) const CHUNK: usize = 16;

/// Splits `0..n` into the whole chunks `0..n − n % CHUNK`, which a vectorized loop covers with
/// no scalar remainder, and, when there is a remainder and `n ≥ CHUNK`, the last `CHUNK`
/// indices `n − CHUNK..n`: a loop of constant length, which compiles to straight vector code.
/// Indices in both are computed twice, so the loop's results must depend only on inputs it does
/// not write. Below `CHUNK` the whole range is the first part.
#[inline(always)]
pub(super) fn split_for_tail(n: usize) -> (Range<usize>, Option<Range<usize>>) {
    if n < CHUNK || n.is_multiple_of(CHUNK) {
        (0..n, None)
    } else {
        (0..n - n % CHUNK, Some(n - CHUNK..n))
    }
}

/// The loop of [`run_springs`] over springs `range`, built once for a uniform rest length
/// `uniform` and once (`PER_SPRING`) for per-spring rest lengths that shrink towards `target`
/// by `rate`; each build is one branch-free loop. It reads the alive flags and writes the
/// tensions and break flags (and per-spring rest lengths). Returns whether any spring broke.
#[inline(always)]
fn spring_loop<const PER_SPRING: bool>(
    ends: &Ends<'_>,
    state: &mut RunState<'_>,
    range: Range<usize>,
    uniform: f32,
    target: &[f32],
    rate: f32,
) -> bool {
    let r = range;
    let (ax, ay, bx, by) = (
        &ends.ax[r.clone()],
        &ends.ay[r.clone()],
        &ends.bx[r.clone()],
        &ends.by[r.clone()],
    );
    let (stiffness, limit) = (&state.stiffness[r.clone()], &state.limit[r.clone()]);
    let (alive, tension) = (&state.alive[r.clone()], &mut state.tension[r.clone()]);
    let flags = &mut state.flags[r.clone()];
    let (rest_lengths, target) = if PER_SPRING {
        (&mut state.rest_lengths[r.clone()], &target[r])
    } else {
        (&mut [][..], &[][..])
    };
    spring_kernel::<PER_SPRING>(
        [ax, ay, bx, by],
        [stiffness, limit],
        alive,
        tension,
        flags,
        rest_lengths,
        target,
        (uniform, rate),
    )
}

/// The loop itself, with the slices it writes as arguments of their own. Rust tells LLVM that
/// a `&mut` argument overlaps no other memory the function touches, and LLVM keeps that when
/// it inlines the function, so the vectorized loop needs no runtime overlap checks. Slices
/// reached through a struct carry no such promise: LLVM then compares every written range
/// with every read one before each loop, a cost that weighs most on narrow rows (see
/// `docs/performance.md`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn spring_kernel<const PER_SPRING: bool>(
    [ax, ay, bx, by]: [&[f32]; 4],
    [stiffness, limit]: [&[f32]; 2],
    alive: &[bool],
    tension: &mut [f32],
    flags: &mut [u8],
    rest_lengths: &mut [f32],
    target: &[f32],
    (uniform, rate): (f32, f32),
) -> bool {
    let n = tension.len();
    let (ax, ay, bx, by) = (&ax[..n], &ay[..n], &bx[..n], &by[..n]);
    let (stiffness, limit, alive, flags) =
        (&stiffness[..n], &limit[..n], &alive[..n], &mut flags[..n]);
    let m = if PER_SPRING { n } else { 0 };
    let (rest_lengths, target) = (&mut rest_lengths[..m], &target[..m]);
    let mut any = false;
    for i in 0..n {
        let r = if PER_SPRING { rest_lengths[i] } else { uniform };
        let (dx, dy) = (bx[i] - ax[i], by[i] - ay[i]);
        let (t, b) = tension_of(dx, dy, r, stiffness[i], limit[i], alive[i]);
        tension[i] = t;
        flags[i] = b as u8;
        any |= b;
        if PER_SPRING {
            rest_lengths[i] = r + rate * (target[i] - r);
        }
    }
    any
}
