//! The storage buffers the layers read: which there are, their sizes against the GPU's limits,
//! and the look uniform.

use bevy::asset::{Handle, RenderAssetUsages};
use bevy::color::{Color, ColorToComponents, LinearRgba};
use bevy::ecs::prelude::*;
use bevy::math::Vec4;
use bevy::render::renderer::RenderDevice;
use bevy::render::storage::ShaderBuffer;

use super::material::MudUniform;
use super::material::{MudCells, MudMaterial};
#[cfg(feature = "render2d")]
use super::material2d::MudMaterial2d;
use super::mesh;
use super::style::MudStyle;
use crate::model::Lattice;

/// Points, springs and triangles of the lattice a render state was built for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Counts {
    pub(super) points: usize,
    pub(super) springs: usize,
    pub(super) triangles: usize,
}

impl Counts {
    pub(super) fn of(lattice: &Lattice) -> Self {
        Self {
            points: lattice.point_count(),
            springs: lattice.spring_count(),
            triangles: lattice.triangles().len(),
        }
    }
}

/// The layers, in the order of [`MudRenderState::layer_entities`].
pub(super) const LAYER_NAMES: [&str; 3] = ["mud", "springs", "points"];
/// The size of the buffer bound in the place of one not in use (the smallest storage buffer).
pub(super) const EMPTY_BUFFER_BYTES: u64 = 16;
/// The size of the [`BufferKind::Drying`] buffer: one `vec4<f32>`.
pub(super) const DRYING_BYTES: u64 = 16;

/// A layer material (they bind the same buffers, see `lattice.wgsl`) with `look` and the
/// buffers of a [`LayerBuffers`].
macro_rules! layer_material {
    ($material:ident, $look:expr, $buffers:expr) => {{
        let get = |kind| $buffers.get(kind).clone();
        $material {
            look: $look,
            positions: get(BufferKind::Positions),
            alive: get(BufferKind::Alive),
            initial_positions: get(BufferKind::InitialPositions),
            triangles: get(BufferKind::Triangles),
            ends: get(BufferKind::Ends),
            rest_lengths: get(BufferKind::RestLengths),
            breaking_strains: get(BufferKind::BreakingStrains),
            marks: get(BufferKind::RimMarks),
            crossings: get(BufferKind::Crossings),
            drying: get(BufferKind::Drying),
        }
    }};
}

/// The storage buffers of a surface's layers, in [`BUFFERS`] order. A buffer no drawn layer
/// reads is `empty`.
#[derive(Debug, Clone)]
pub(super) struct LayerBuffers {
    /// Bound in the place of every buffer not in use (16 bytes).
    pub(super) empty: Handle<ShaderBuffer>,
    /// One per [`BufferKind`].
    pub(super) slots: [Handle<ShaderBuffer>; BUFFERS.len()],
}

impl LayerBuffers {
    pub(super) fn new(empty: Handle<ShaderBuffer>) -> Self {
        Self {
            slots: std::array::from_fn(|_| empty.clone()),
            empty,
        }
    }

    pub(super) fn get(&self, kind: BufferKind) -> &Handle<ShaderBuffer> {
        &self.slots[kind as usize]
    }

    /// The springs' and points' material, reading these buffers.
    pub(super) fn debug_material(&self, look: MudUniform) -> MudMaterial {
        layer_material!(MudMaterial, look, self)
    }

    /// The mud's material extension, reading these buffers.
    pub(super) fn cells(&self, look: MudUniform) -> MudCells {
        layer_material!(MudCells, look, self)
    }

    /// The layers' 2D material, reading these buffers.
    #[cfg(feature = "render2d")]
    pub(super) fn material_2d(&self, look: MudUniform) -> MudMaterial2d {
        layer_material!(MudMaterial2d, look, self)
    }
}

/// The storage buffers the layers read. Those [`BufferKind::is_per_frame`] names are written in
/// frames the simulation changed them, the spring arrays as they are (no per-spring work on the
/// CPU); the rest are built once.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum BufferKind {
    /// Point positions (every layer), 8 bytes a point.
    Positions,
    /// Spring flags, one byte a spring (mud and springs).
    Alive,
    /// Rest lengths (springs), 4 bytes a spring.
    RestLengths,
    /// Breaking strains (springs), 4 bytes a spring.
    BreakingStrains,
    /// Initial point positions (mud: the floor, UVs and the look), 8 bytes a point.
    InitialPositions,
    /// Corners and springs of each triangle (mud), 24 bytes a triangle.
    Triangles,
    /// The two ends of each spring (springs), 8 bytes a spring.
    Ends,
    /// Which points are on a crack's rim (mud), one byte a point, written on the GPU by the
    /// rim pass ([`rims`]) whenever the spring flags are uploaded.
    RimMarks,
    /// Where each broken spring's crack crosses it (mud), one byte a spring, from
    /// [`CrackCrossings`](crate::crack_edges::CrackCrossings) whenever springs broke.
    Crossings,
    /// The mud's length per unit of initial length (mud: the cracks' gaps), 16 bytes.
    Drying,
}

impl BufferKind {
    /// Whether the buffer is written from the simulation's arrays every frame they change (else
    /// it is built once from the lattice, or, for [`Self::Crossings`], written in the frames
    /// springs broke).
    pub(super) fn is_per_frame(self) -> bool {
        matches!(
            self,
            Self::Positions
                | Self::Alive
                | Self::RestLengths
                | Self::BreakingStrains
                | Self::Drying
        )
    }
}

/// Every [`BufferKind`], with the layers (mud, springs, points) that read it and its name in
/// warnings.
pub(super) const BUFFERS: [(BufferKind, [bool; 3], &str); 10] = [
    (BufferKind::Positions, [true; 3], "point position"),
    (BufferKind::Alive, [true, true, false], "spring flag"),
    (BufferKind::RestLengths, [false, true, false], "rest length"),
    (
        BufferKind::BreakingStrains,
        [false, true, false],
        "breaking strain",
    ),
    (
        BufferKind::InitialPositions,
        [true, false, false],
        "initial position",
    ),
    (
        BufferKind::Triangles,
        [true, false, false],
        "triangle table",
    ),
    (BufferKind::Ends, [false, true, false], "spring end"),
    (BufferKind::RimMarks, [true, false, false], "rim mark"),
    (
        BufferKind::Crossings,
        [true, false, false],
        "crack crossing",
    ),
    (BufferKind::Drying, [true, false, false], "drying"),
];

/// Whether a drawn layer reads buffer `i` of [`BUFFERS`].
pub(super) fn buffer_needed(i: usize, drawn: [bool; 3]) -> bool {
    (0..3).any(|layer| drawn[layer] && BUFFERS[i].1[layer])
}

/// Bytes of each layer's mesh and of each storage buffer for a lattice, and the elements each
/// layer's packed vertices name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct LayerSizes {
    /// Vertex data of the mud, springs and points meshes.
    pub(super) vertex_bytes: [u64; 3],
    /// One per [`BUFFERS`] entry.
    pub(super) buffers: [u64; BUFFERS.len()],
    /// The largest count of elements each layer's vertices name.
    pub(super) elements: [u64; 3],
}

impl LayerSizes {
    pub(super) fn of(lattice: &Lattice) -> Self {
        let counts = Counts::of(lattice);
        let (points, springs, triangles) = (
            counts.points as u64,
            counts.springs as u64,
            counts.triangles as u64,
        );
        let v = mesh::VERTEX_BYTES;
        let buffers = BUFFERS.map(|(kind, _, _)| match kind {
            BufferKind::Positions | BufferKind::InitialPositions => 8 * points,
            BufferKind::Alive => springs.next_multiple_of(4),
            BufferKind::RestLengths | BufferKind::BreakingStrains => 4 * springs,
            BufferKind::Triangles => 4 * mesh::TABLE_WORDS * triangles,
            BufferKind::Ends => 8 * springs,
            BufferKind::RimMarks => points.next_multiple_of(4),
            BufferKind::Crossings => springs.next_multiple_of(4),
            BufferKind::Drying => DRYING_BYTES,
        });
        Self {
            vertex_bytes: [
                mesh::mud_vertex_count(lattice) as u64 * v,
                6 * springs * v,
                6 * points * v,
            ],
            buffers,
            elements: [triangles.max(points), springs, points],
        }
    }

    /// Bytes of GPU memory with the `drawn` layers (mud, springs, points) drawn: their meshes'
    /// vertex data, the buffers they read, 16 bytes for each buffer not in use and for the
    /// empty buffer bound in their place.
    pub(super) fn gpu_bytes(&self, drawn: [bool; 3]) -> u64 {
        let meshes: u64 = (0..3)
            .filter(|&i| drawn[i])
            .map(|i| self.vertex_bytes[i])
            .sum();
        let buffers: u64 = (0..BUFFERS.len())
            .map(|i| {
                if buffer_needed(i, drawn) {
                    self.buffers[i].max(EMPTY_BUFFER_BYTES)
                } else {
                    EMPTY_BUFFER_BYTES
                }
            })
            .sum();
        meshes + buffers + EMPTY_BUFFER_BYTES
    }

    /// Bytes written in a frame with the `drawn` layers: the per-frame buffers they read.
    pub(super) fn upload_bytes(&self, drawn: [bool; 3]) -> u64 {
        (0..BUFFERS.len())
            .filter(|&i| BUFFERS[i].0.is_per_frame() && buffer_needed(i, drawn))
            .map(|i| self.buffers[i])
            .sum()
    }

    /// Why layer `i` cannot be drawn within `limits`: the first of its buffers over a limit,
    /// or more elements than its packed vertices can name.
    pub(super) fn over_limit(&self, i: usize, limits: BufferLimits) -> Option<String> {
        let layer = LAYER_NAMES[i];
        if self.elements[i] > mesh::MAX_ELEMENTS[i] {
            return Some(format!(
                "the {layer} layer names {} elements, more than its vertices can hold ({})",
                self.elements[i],
                mesh::MAX_ELEMENTS[i]
            ));
        }
        let storage = (0..BUFFERS.len())
            .filter(|&b| BUFFERS[b].1[i])
            .map(|b| (BUFFERS[b].2, "storage buffer", self.buffers[b], true));
        std::iter::once(("mesh", "vertex buffer", self.vertex_bytes[i], false))
            .chain(storage)
            .find_map(|(what, buffer, bytes, storage)| {
                let (limit, name) = if bytes > limits.buffer {
                    (limits.buffer, "max_buffer_size")
                } else if storage && bytes > limits.storage_binding {
                    (limits.storage_binding, "max_storage_buffer_binding_size")
                } else {
                    return None;
                };
                Some(format!(
                    "its {what} {buffer} would take {bytes} bytes, over this GPU's {name} of \
                     {limit} bytes"
                ))
            })
    }
}

/// The GPU's limits on buffer sizes that matter to the layers, read from the
/// [`RenderDevice`]; a `BufferLimits` resource in the main world lowers them (for tests). With
/// neither, nothing is limited (nothing is drawn either).
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct BufferLimits {
    /// `max_storage_buffer_binding_size`.
    pub storage_binding: u64,
    /// `max_buffer_size`.
    pub buffer: u64,
}

impl BufferLimits {
    pub(super) const NONE: Self = Self {
        storage_binding: u64::MAX,
        buffer: u64::MAX,
    };

    pub(super) fn get(device: Option<&RenderDevice>, lower: Option<&BufferLimits>) -> Self {
        let device = device.map_or(Self::NONE, |d| {
            let l = d.limits();
            Self {
                storage_binding: l.max_storage_buffer_binding_size,
                buffer: l.max_buffer_size,
            }
        });
        let lower = lower.copied().unwrap_or(Self::NONE);
        Self {
            storage_binding: device.storage_binding.min(lower.storage_binding),
            buffer: device.buffer.min(lower.buffer),
        }
    }
}

/// The look uniform of a surface with `style`, lattice spacing `spacing` and mud base color
/// `mud_color` (the deferred path tints the floor relative to it).
pub(super) fn uniform(style: &MudStyle, spacing: f32, mud_color: Color) -> MudUniform {
    let style = style.finite();
    let a = spacing;
    MudUniform {
        mud_color: Vec4::from_array(LinearRgba::from(mud_color).to_f32_array()),
        floor_color: Vec4::from_array(LinearRgba::from(style.floor_color).to_f32_array()),
        sizes: Vec4::new(
            style.thickness * a,
            0.5 * style.line_width * a,
            0.5 * style.point_size * a,
            style.variation,
        ),
        extra: Vec4::new(a, style.rim_darkening, style.roughness, style.curl * a),
    }
}

/// A storage buffer holding `data` (padded to at least 16 bytes), uploaded once and then
/// written in place.
pub(super) fn gpu_buffer(mut data: Vec<u8>) -> ShaderBuffer {
    data.resize(data.len().max(EMPTY_BUFFER_BYTES as usize), 0);
    ShaderBuffer {
        data: Some(data),
        asset_usage: RenderAssetUsages::RENDER_WORLD,
        ..ShaderBuffer::default()
    }
}

/// A storage buffer of `len` copies of `value`.
pub(super) fn filled_buffer<T: bytemuck::Pod>(value: T, len: usize) -> ShaderBuffer {
    gpu_buffer(bytemuck::bytes_of(&value).repeat(len))
}
