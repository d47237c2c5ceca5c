//! What a surface on a lattice allocates, the limit it is held to, and fallible allocation.

use super::error::AllocFailure;

/// Makes room for `n` elements in `v` (which must be empty or have room already), reporting an
/// allocator failure (or a size past `isize::MAX`) as an error instead of aborting.
pub(crate) fn reserve_exact<T>(
    v: &mut Vec<T>,
    n: usize,
    what: &'static str,
) -> Result<(), AllocFailure> {
    v.try_reserve_exact(n.saturating_sub(v.len()))
        .map_err(|_| AllocFailure {
            what,
            bytes: (n as u64).saturating_mul(size_of::<T>() as u64),
        })
}

/// Bytes `v` holds on the heap: its capacity, not its length (what was allocated).
pub(crate) fn heap_bytes<T>(v: &Vec<T>) -> u64 {
    (v.capacity() as u64).saturating_mul(size_of::<T>() as u64)
}

/// Bytes a surface allocates per point: the lattice's position and fixed flag (9), the
/// [`PointArrays`](crate::model::PointArrays) (position, velocity, force, mass, fixed flag: 29)
/// and the step's second position buffer (the fast kernel's next positions, or the plain
/// kernel's last good positions: 8).
const BYTES_PER_POINT: u64 = 9 + 29 + 8;
/// Bytes a surface allocates per spring: the lattice's ends and initial length (12) and the
/// [`SpringArrays`](crate::model::SpringArrays) (ends, five lengths and limits, alive flag: 29).
const BYTES_PER_SPRING: u64 = 12 + 29;
/// Bytes the lattice keeps per triangle: its corners and its springs.
const BYTES_PER_TRIANGLE: u64 = 24;
/// The fast kernel's workspace on a grid, per row (the per-row kinetic energies).
const GRID_BYTES_PER_ROW: u64 = 8;
/// The fast kernel's workspace on a grid, per column: its bands' scratch rows (about 49 bytes
/// per column per band) and boundaries, rounded up for up to 8 bands.
const GRID_BYTES_PER_COLUMN: u64 = 512;
/// The fast kernel's workspace on a grid, whatever its size: each band's scratch rows start
/// and end in whole cache lines with room past their ends (about 1.8 KiB a band), for up to 8
/// bands.
const GRID_BYTES_FIXED: u64 = 8 << 11;
/// The fast kernel's workspace on a grid, per spring: its copy of the rest lengths, to take a
/// step back where they differ from spring to spring (a jittered grid, a healed crack).
const GRID_BYTES_PER_SPRING: u64 = 4;
/// Fallback for [`default_max_lattice_bytes`] where the machine's memory cannot be read (4 GiB).
pub const FALLBACK_MAX_LATTICE_BYTES: u64 = 4 << 30;

/// Bytes of memory a surface on a lattice of `points` points, `springs` springs and `triangles`
/// triangles allocates for its simulation state: the lattice's arrays, the
/// [`PointArrays`](crate::model::PointArrays), the
/// [`SpringArrays`](crate::model::SpringArrays) and the step's workspace (for a grid of
/// `(width, height)`, the fast kernel's too). `None` on overflow.
///
/// Not counted: the other schemes' workspaces (allocated at their first step: about 90 bytes
/// per point for the exact scheme and automatic substeps, 300 for the quasistatic scheme,
/// about 60 more for its local solver's spring rows and window marks and about 170 more for its
/// multigrid preconditioner, on surfaces of 1,000 points or more), the
/// lists of springs broken in a step (4 bytes a break), and drawing (see the `render` module).
pub fn state_bytes(
    points: usize,
    springs: usize,
    triangles: usize,
    grid: Option<(usize, usize)>,
) -> Option<u64> {
    let grid_bytes = match grid {
        Some((w, h)) => (w as u64)
            .checked_mul(GRID_BYTES_PER_COLUMN)?
            .checked_add((h as u64).checked_mul(GRID_BYTES_PER_ROW)?)?
            .checked_add((springs as u64).checked_mul(GRID_BYTES_PER_SPRING)?)?
            .checked_add(GRID_BYTES_FIXED)?,
        None => 0,
    };
    (points as u64)
        .checked_mul(BYTES_PER_POINT)?
        .checked_add((springs as u64).checked_mul(BYTES_PER_SPRING)?)?
        .checked_add((triangles as u64).checked_mul(BYTES_PER_TRIANGLE)?)?
        .checked_add(grid_bytes)
}

/// The default limit on a lattice's simulation state ([`state_bytes`]): a quarter of the
/// machine's memory, or [`FALLBACK_MAX_LATTICE_BYTES`] (4 GiB) where that cannot be read.
///
/// On Linux the memory is `MemTotal` in `/proc/meminfo`, or the cgroup v2 limit in
/// `/sys/fs/cgroup/memory.max` where that is lower; elsewhere the fallback applies. Read once
/// and cached.
pub fn default_max_lattice_bytes() -> u64 {
    static LIMIT: std::sync::OnceLock<u64> = std::sync::OnceLock::new();
    *LIMIT.get_or_init(|| {
        machine_memory_bytes()
            .map(|m| m / 4)
            .filter(|&m| m > 0)
            .unwrap_or(FALLBACK_MAX_LATTICE_BYTES)
    })
}

/// The machine's memory in bytes (see [`default_max_lattice_bytes`]), `None` where unknown.
fn machine_memory_bytes() -> Option<u64> {
    if !cfg!(target_os = "linux") {
        return None;
    }
    let total = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|text| parse_mem_total(&text));
    let cgroup = std::fs::read_to_string("/sys/fs/cgroup/memory.max")
        .ok()
        .and_then(|text| text.trim().parse::<u64>().ok());
    match (total, cgroup) {
        (Some(t), Some(c)) => Some(t.min(c)),
        (t, c) => t.or(c),
    }
}

/// `MemTotal` of a `/proc/meminfo` text, in bytes.
pub(super) fn parse_mem_total(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemTotal:"))?;
    let mut words = line["MemTotal:".len()..].split_whitespace();
    let value: u64 = words.next()?.parse().ok()?;
    let unit = match words.next() {
        Some("kB") => 1024,
        None => 1,
        Some(_) => return None,
    };
    value.checked_mul(unit)
}
